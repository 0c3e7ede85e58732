//! The occlusion graph of one image: who hides whom, from the predicted masks.
//!
//! **Edge rule.** Instance A occludes instance B when A's *visible* mask covers B's *invisible*
//! region (B's amodal mask minus its visible mask): the pixels where B is known to exist but A is
//! what the camera sees. An edge A → B is kept when the overlap has at least
//! [`GraphOptions::min_pixels`] pixels *and* covers at least [`GraphOptions::min_fraction`] of
//! B's invisible region.
//!
//! **Depth** (optional, millimetres, at the masks' size) is a sanity check and a tie-break. Along
//! the occlusion boundary — A's overlap pixels within [`GraphOptions::boundary_px`] of B's visible
//! pixels, and B's visible pixels within the same distance of the overlap — the medians give
//! `depth_gap_mm = median(B) − median(A)`, positive when A is in front as it must be. An edge whose
//! gap is below `−depth_margin_mm` contradicts the depth and is rejected. Where both A → B and
//! B → A pass, the pair keeps one direction: the larger depth gap, else the larger overlap.
//!
//! **Confidence** of an edge = `pixels / (pixels + min_pixels)` (how much evidence the masks give)
//! × `1 / (1 + exp(−depth_gap_mm / depth_scale_mm))` when the gap is known (how clearly the depth
//! puts A in front), else × 1.
//!
//! **Cycles** (A → B → C → A: possible with three objects, or with wrong masks) are broken by
//! removing, cycle after cycle, the cycle's lowest-confidence edge (ties: fewer pixels, then the
//! larger occluder index). Removed edges stay in [`OcclusionGraph::edges`] with
//! `cycle_broken: true` and are listed in [`OcclusionGraph::broken_cycles`]; the layers are computed
//! on the remaining acyclic graph: layer 0 = nothing in front, else 1 + the largest layer among the
//! instance's occluders.

use crate::preprocess::DepthImage;
use crate::structures::{AmodalInstances, BitMask};
use serde::{Deserialize, Serialize};

/// Thresholds of the edge rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GraphOptions {
    /// Minimum overlap (pixels) of A's visible mask with B's invisible region.
    pub min_pixels: u64,
    /// Minimum fraction of B's invisible region that the overlap covers.
    pub min_fraction: f64,
    /// How far (pixels, Chebyshev) from the boundary the depth samples are taken.
    pub boundary_px: usize,
    /// An edge whose occluder is farther than the occludee by more than this (mm) is rejected.
    pub depth_margin_mm: f64,
    /// Scale (mm) of the depth term of the confidence.
    pub depth_scale_mm: f64,
    /// Fewer valid depth samples on either side than this: the depth is not used for the edge.
    pub min_depth_samples: usize,
}

impl Default for GraphOptions {
    fn default() -> Self {
        GraphOptions { min_pixels: 20, min_fraction: 0.01, boundary_px: 3, depth_margin_mm: 10.0, depth_scale_mm: 10.0, min_depth_samples: 5 }
    }
}

/// One directed edge: `occluder` hides `pixels` pixels of `occludee`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OcclusionEdge {
    /// Instance index (in the predictions' order) of the object in front.
    pub occluder: usize,
    /// Instance index of the object behind.
    pub occludee: usize,
    /// |visible(occluder) ∧ invisible(occludee)|.
    pub pixels: u64,
    /// `pixels / |invisible(occludee)|`.
    pub fraction: f64,
    /// Median occludee depth − median occluder depth along the boundary (mm), when measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_gap_mm: Option<f64>,
    /// In (0, 1]; see the module documentation.
    pub confidence: f64,
    /// Removed to break a cycle: not used for the layers nor the removal order.
    #[serde(default)]
    pub cycle_broken: bool,
}

/// A cycle found among the edges and the edge removed to break it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BrokenCycle {
    /// The instances of the cycle, each occluding the next (and the last the first).
    pub cycle: Vec<usize>,
    /// The removed edge `[occluder, occludee]`.
    pub removed: [usize; 2],
    /// Why that edge: the rule applied.
    pub rule: String,
}

/// A candidate edge that passed the area thresholds but was not kept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RejectedEdge {
    pub occluder: usize,
    pub occludee: usize,
    pub pixels: u64,
    /// `depth` (the occluder is behind by more than the margin) or `reverse` (the opposite
    /// direction of the pair was kept).
    pub reason: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_gap_mm: Option<f64>,
}

/// The occlusion graph of one image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OcclusionGraph {
    /// Number of instances (indices run 0..num_instances).
    pub num_instances: usize,
    /// Kept edges, sorted by (occluder, occludee).
    pub edges: Vec<OcclusionEdge>,
    /// Per instance: 0 = nothing in front, else 1 + the largest layer of its occluders.
    pub layers: Vec<usize>,
    pub broken_cycles: Vec<BrokenCycle>,
    pub rejected: Vec<RejectedEdge>,
    /// Whether depth was given.
    pub used_depth: bool,
    /// The thresholds it was built with.
    pub options: GraphOptions,
}

impl OcclusionGraph {
    /// The edges that define the order (not removed for a cycle).
    pub fn dag_edges(&self) -> impl Iterator<Item = &OcclusionEdge> {
        self.edges.iter().filter(|e| !e.cycle_broken)
    }

    /// Direct occluders of `i` (all kept edges, cycle-broken ones included).
    pub fn occluders_of(&self, i: usize) -> Vec<usize> {
        self.edges.iter().filter(|e| e.occludee == i).map(|e| e.occluder).collect()
    }

    /// Whether `a` → `b` is a kept edge.
    pub fn has_edge(&self, a: usize, b: usize) -> bool {
        self.edges.iter().any(|e| e.occluder == a && e.occludee == b)
    }

    /// Every instance that hides `i` directly or through others (transitive occluders over all
    /// kept edges), sorted; `i` itself is never included.
    pub fn transitive_occluders(&self, i: usize) -> Vec<usize> {
        transitive_occluders(self.num_instances, self.edges.iter().map(|e| (e.occluder, e.occludee)), i)
    }
}

/// Transitive occluders of `target` in the edge list `(occluder, occludee)`, sorted.
pub fn transitive_occluders(n: usize, edges: impl Iterator<Item = (usize, usize)>, target: usize) -> Vec<usize> {
    let mut into: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (a, b) in edges {
        if a < n && b < n {
            into[b].push(a);
        }
    }
    let mut seen = vec![false; n];
    let mut stack = vec![target];
    if target < n {
        seen[target] = true;
    }
    let mut out = Vec::new();
    while let Some(v) = stack.pop() {
        for &u in into.get(v).map(|v| v.as_slice()).unwrap_or(&[]) {
            if !seen[u] {
                seen[u] = true;
                out.push(u);
                stack.push(u);
            }
        }
    }
    out.sort_unstable();
    out
}

/// Median of the valid (finite, > 0) depth values at `pixels`.
fn median_depth(depth: &[f32], width: usize, pixels: &[(usize, usize)]) -> (Option<f64>, usize) {
    let mut v: Vec<f32> = pixels.iter().map(|&(y, x)| depth[y * width + x]).filter(|d| d.is_finite() && *d > 0.0).collect();
    if v.is_empty() {
        return (None, 0);
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    let m = if n % 2 == 1 { v[n / 2] as f64 } else { 0.5 * (v[n / 2 - 1] as f64 + v[n / 2] as f64) };
    (Some(m), n)
}

/// Whether `m` has a pixel within Chebyshev distance `r` of (y, x).
fn near(m: &BitMask, y: usize, x: usize, r: usize) -> bool {
    let (h, w) = m.size();
    for yy in y.saturating_sub(r)..=(y + r).min(h - 1) {
        for xx in x.saturating_sub(r)..=(x + r).min(w - 1) {
            if m.get(yy, xx) {
                return true;
            }
        }
    }
    false
}

/// `depth_gap_mm` of A → B: median depth of B's visible pixels near the overlap minus that of the
/// overlap pixels near B's visible mask.
fn boundary_gap(overlap: &BitMask, visible_b: &BitMask, depth: &[f32], opts: &GraphOptions) -> Option<f64> {
    let (_, w) = overlap.size();
    let r = opts.boundary_px.max(1);
    let a_side: Vec<(usize, usize)> = overlap.ones().filter(|&(y, x)| near(visible_b, y, x, r)).collect();
    if a_side.is_empty() {
        return None;
    }
    // B's visible pixels near the overlap: look only around the overlap's bounding box.
    let (mut y0, mut x0, mut y1, mut x1) = (usize::MAX, usize::MAX, 0, 0);
    for &(y, x) in &a_side {
        y0 = y0.min(y);
        x0 = x0.min(x);
        y1 = y1.max(y);
        x1 = x1.max(x);
    }
    let (h, _) = overlap.size();
    let mut b_side = Vec::new();
    for y in y0.saturating_sub(r)..=(y1 + r).min(h - 1) {
        for x in x0.saturating_sub(r)..=(x1 + r).min(w - 1) {
            if visible_b.get(y, x) && near(overlap, y, x, r) {
                b_side.push((y, x));
            }
        }
    }
    let (da, na) = median_depth(depth, w, &a_side);
    let (db, nb) = median_depth(depth, w, &b_side);
    match (da, db) {
        (Some(a), Some(b)) if na >= opts.min_depth_samples && nb >= opts.min_depth_samples => Some(b - a),
        _ => None,
    }
}

fn confidence(pixels: u64, gap: Option<f64>, opts: &GraphOptions) -> f64 {
    let area = pixels as f64 / (pixels as f64 + opts.min_pixels.max(1) as f64);
    let depth = gap.map_or(1.0, |g| 1.0 / (1.0 + (-g / opts.depth_scale_mm.max(1e-9)).exp()));
    area * depth
}

/// Builds the graph from visible and amodal masks (all of one size). `depth_mm`: row-major depth
/// in millimetres at that size (0 or non-finite = no measurement).
pub fn build_graph_from_masks(visible: &[BitMask], amodal: &[BitMask], depth_mm: Option<&[f32]>, opts: &GraphOptions) -> OcclusionGraph {
    let n = visible.len().min(amodal.len());
    let size = visible.first().map(|m| m.size()).unwrap_or((0, 0));
    let depth = depth_mm.filter(|d| d.len() == size.0 * size.1 && n > 0);
    let invisible: Vec<BitMask> = (0..n).map(|i| amodal[i].and_not(&visible[i]).unwrap_or_else(|_| BitMask::new(size.0, size.1))).collect();
    let inv_area: Vec<u64> = invisible.iter().map(|m| m.count()).collect();

    // Candidates that pass the area thresholds.
    let mut cand: Vec<OcclusionEdge> = Vec::new();
    let mut rejected = Vec::new();
    for b in 0..n {
        if inv_area[b] == 0 {
            continue;
        }
        for a in 0..n {
            if a == b {
                continue;
            }
            let pixels = visible[a].and_count(&invisible[b]);
            let fraction = pixels as f64 / inv_area[b] as f64;
            if pixels == 0 || pixels < opts.min_pixels || fraction < opts.min_fraction {
                continue;
            }
            let gap = depth.and_then(|d| {
                let overlap = visible[a].and(&invisible[b]).ok()?;
                boundary_gap(&overlap, &visible[b], d, opts)
            });
            if gap.is_some_and(|g| g < -opts.depth_margin_mm) {
                rejected.push(RejectedEdge { occluder: a, occludee: b, pixels, reason: "depth".into(), depth_gap_mm: gap });
                continue;
            }
            cand.push(OcclusionEdge { occluder: a, occludee: b, pixels, fraction, depth_gap_mm: gap, confidence: confidence(pixels, gap, opts), cycle_broken: false });
        }
    }
    // Mutual pairs keep one direction.
    let mut drop = vec![false; cand.len()];
    for i in 0..cand.len() {
        for j in i + 1..cand.len() {
            let (e, f) = (&cand[i], &cand[j]);
            if e.occluder == f.occludee && e.occludee == f.occluder {
                let keep_e = match (e.depth_gap_mm, f.depth_gap_mm) {
                    (Some(ge), Some(gf)) if ge != gf => ge > gf,
                    _ => (e.pixels, std::cmp::Reverse(e.occluder)) >= (f.pixels, std::cmp::Reverse(f.occluder)),
                };
                let loser = if keep_e { j } else { i };
                drop[loser] = true;
            }
        }
    }
    let mut edges = Vec::new();
    for (k, e) in cand.into_iter().enumerate() {
        if drop[k] {
            rejected.push(RejectedEdge { occluder: e.occluder, occludee: e.occludee, pixels: e.pixels, reason: "reverse".into(), depth_gap_mm: e.depth_gap_mm });
        } else {
            edges.push(e);
        }
    }
    edges.sort_by_key(|e| (e.occluder, e.occludee));
    rejected.sort_by_key(|e| (e.occluder, e.occludee));
    let broken_cycles = break_cycles(n, &mut edges);
    let layers = layers(n, &edges);
    OcclusionGraph { num_instances: n, edges, layers, broken_cycles, rejected, used_depth: depth.is_some(), options: *opts }
}

/// The graph every entry point writes (`uoais infer`, the service, the Python package, `plan`
/// with a model): with the frame's depth where it is in the masks' frame (results at the input
/// size), without it where it is not (network-size results of a resized input).
pub fn graph_of_frame(inst: &AmodalInstances, depth: Option<&DepthImage>, opts: &GraphOptions) -> OcclusionGraph {
    let depth_mm = depth.filter(|d| (d.height, d.width) == inst.image_size).map(|d| d.mm.as_slice());
    build_graph(inst, depth_mm, opts)
}

/// Builds the graph of predicted instances (their visible and amodal masks).
pub fn build_graph(inst: &AmodalInstances, depth_mm: Option<&[f32]>, opts: &GraphOptions) -> OcclusionGraph {
    build_graph_from_masks(&inst.visible_masks, &inst.amodal_masks, depth_mm, opts)
}

/// A cycle among the non-broken edges, as a list of edge indices, if any.
fn find_cycle(n: usize, edges: &[OcclusionEdge]) -> Option<Vec<usize>> {
    let mut out: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
    for (k, e) in edges.iter().enumerate().filter(|(_, e)| !e.cycle_broken) {
        out[e.occluder].push((e.occludee, k));
    }
    // Iterative DFS with colours; `via[v]` = edge that reached v.
    let mut colour = vec![0u8; n];
    let mut via = vec![usize::MAX; n];
    for s in 0..n {
        if colour[s] != 0 {
            continue;
        }
        let mut stack = vec![(s, 0usize)];
        colour[s] = 1;
        while let Some(&mut (v, ref mut next)) = stack.last_mut() {
            if *next < out[v].len() {
                let (u, k) = out[v][*next];
                *next += 1;
                if colour[u] == 0 {
                    colour[u] = 1;
                    via[u] = k;
                    stack.push((u, 0));
                } else if colour[u] == 1 {
                    // Back edge v → u closes a cycle u → … → v → u.
                    let mut cyc = vec![k];
                    let mut w = v;
                    while w != u {
                        let e = via[w];
                        cyc.push(e);
                        w = edges[e].occluder;
                    }
                    cyc.reverse();
                    return Some(cyc);
                }
            } else {
                colour[v] = 2;
                stack.pop();
            }
        }
    }
    None
}

fn break_cycles(n: usize, edges: &mut [OcclusionEdge]) -> Vec<BrokenCycle> {
    let mut broken = Vec::new();
    while let Some(cyc) = find_cycle(n, edges) {
        let weakest = *cyc
            .iter()
            .min_by(|&&i, &&j| {
                let (a, b) = (&edges[i], &edges[j]);
                a.confidence.total_cmp(&b.confidence).then(a.pixels.cmp(&b.pixels)).then(b.occluder.cmp(&a.occluder))
            })
            .expect("a cycle has edges");
        // The cycle's instances, starting at the removed edge's occludee.
        let mut members: Vec<usize> = cyc.iter().map(|&k| edges[k].occluder).collect();
        let start = members.iter().position(|&v| v == edges[weakest].occludee).unwrap_or(0);
        members.rotate_left(start);
        edges[weakest].cycle_broken = true;
        broken.push(BrokenCycle {
            cycle: members,
            removed: [edges[weakest].occluder, edges[weakest].occludee],
            rule: "lowest confidence (ties: fewer pixels, then larger occluder index)".into(),
        });
    }
    broken
}

/// Longest-path layers over the acyclic (non-broken) edges.
fn layers(n: usize, edges: &[OcclusionEdge]) -> Vec<usize> {
    let mut indeg = vec![0usize; n];
    let mut out: Vec<Vec<usize>> = vec![Vec::new(); n];
    for e in edges.iter().filter(|e| !e.cycle_broken) {
        out[e.occluder].push(e.occludee);
        indeg[e.occludee] += 1;
    }
    let mut layer = vec![0usize; n];
    let mut queue: std::collections::VecDeque<usize> = (0..n).filter(|&v| indeg[v] == 0).collect();
    while let Some(v) = queue.pop_front() {
        for &u in &out[v] {
            layer[u] = layer[u].max(layer[v] + 1);
            indeg[u] -= 1;
            if indeg[u] == 0 {
                queue.push_back(u);
            }
        }
    }
    layer
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A `h × w` mask with the rectangle `[y0, y1) × [x0, x1)` set (shared by the scene tests).
    pub(crate) fn rect(h: usize, w: usize, y0: usize, x0: usize, y1: usize, x1: usize) -> BitMask {
        let mut m = BitMask::new(h, w);
        for y in y0..y1 {
            for x in x0..x1 {
                m.set(y, x, true);
            }
        }
        m
    }

    #[test]
    fn two_overlapping_rectangles() {
        // A (front) covers the right part of B's amodal rectangle.
        let (h, w) = (40, 60);
        let a_amodal = rect(h, w, 10, 20, 30, 40);
        let b_amodal = rect(h, w, 10, 5, 30, 30);
        let b_visible = b_amodal.and_not(&a_amodal).unwrap();
        let g = build_graph_from_masks(&[a_amodal.clone(), b_visible], &[a_amodal, b_amodal], None, &GraphOptions::default());
        assert_eq!(g.edges.len(), 1);
        assert_eq!((g.edges[0].occluder, g.edges[0].occludee, g.edges[0].pixels), (0, 1, 200));
        assert_eq!(g.layers, vec![0, 1]);
        assert!(g.broken_cycles.is_empty());
    }

    #[test]
    fn depth_rejects_an_impossible_edge_and_cycles_are_broken() {
        let (h, w) = (40, 60);
        let a_amodal = rect(h, w, 10, 20, 30, 40);
        let b_amodal = rect(h, w, 10, 5, 30, 30);
        let b_visible = b_amodal.and_not(&a_amodal).unwrap();
        // A is 100 mm *behind* B: the edge contradicts the depth.
        let mut depth = vec![0f32; h * w];
        for (y, x) in a_amodal.ones() {
            depth[y * w + x] = 900.0;
        }
        for (y, x) in b_visible.ones() {
            depth[y * w + x] = 800.0;
        }
        let g = build_graph_from_masks(&[a_amodal.clone(), b_visible], &[a_amodal, b_amodal], Some(&depth), &GraphOptions::default());
        assert!(g.edges.is_empty());
        assert_eq!(g.rejected.len(), 1);
        assert_eq!(g.rejected[0].reason, "depth");

        // Three edges in a ring: one is removed, the layers are a chain.
        let mk = |a, b, pixels| OcclusionEdge { occluder: a, occludee: b, pixels, fraction: 0.5, depth_gap_mm: None, confidence: pixels as f64 / (pixels as f64 + 20.0), cycle_broken: false };
        let mut edges = vec![mk(0, 1, 100), mk(1, 2, 50), mk(2, 0, 30)];
        let broken = break_cycles(3, &mut edges);
        assert_eq!(broken.len(), 1);
        assert_eq!(broken[0].removed, [2, 0]);
        assert_eq!(broken[0].cycle, vec![0, 1, 2]);
        assert_eq!(layers(3, &edges), vec![0, 1, 2]);
        assert_eq!(transitive_occluders(3, edges.iter().map(|e| (e.occluder, e.occludee)), 0), vec![1, 2]);
    }
}
