//! Retrieval planning: which objects to take away, in which order, before a target can be grasped.
//!
//! Two rules, both on an [`OcclusionGraph`]:
//! * [`Rule::Paper`] — the UOAIS-Net paper's robot demo: "if the target is occluded, remove the
//!   nearest unoccluded object until the target is unoccluded". *Unoccluded* = no kept edge from
//!   an object still on the table; *nearest* = the smallest image distance (pixels) between the
//!   candidate's visible-mask centroid and the target's amodal-mask centroid (the whole target,
//!   hidden part included), ties by the lower instance index — or, when every instance has a 3-D
//!   centroid (camera intrinsics and depth: [`InstancePlaces::with_metric_centroids`]), the
//!   distance in metres between the visible 3-D centroids. The target is "unoccluded" once no
//!   remaining object has an edge into it. When every remaining object is occluded (a cycle), the
//!   nearest object with no acyclic-graph edge from a remaining object is taken.
//! * [`Rule::Graph`] — exactly the target's transitive occluders (everything that hides it,
//!   directly or by hiding one of its occluders), leaves first: at each step the candidates are
//!   the set's members that no remaining member hides (acyclic edges), nearest first as above.
//!
//! A target that nothing hides gets an empty plan.

use super::graph::OcclusionGraph;
use crate::structures::{AmodalInstances, BitMask};
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

/// Which removal rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Rule {
    Paper,
    Graph,
}

impl Rule {
    pub const ALL: [Rule; 2] = [Rule::Paper, Rule::Graph];

    pub fn name(self) -> &'static str {
        match self {
            Rule::Paper => "paper",
            Rule::Graph => "graph",
        }
    }
}

/// Where each instance is, for "nearest".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InstancePlaces {
    /// Visible-mask centroid `[x, y]` (pixels) per instance; the amodal one when nothing is visible.
    pub visible_centroids: Vec<[f64; 2]>,
    /// Amodal-mask centroid `[x, y]` per instance.
    pub amodal_centroids: Vec<[f64; 2]>,
    /// Visible 3-D centroid (camera frame, m) per instance, when every instance has one: then
    /// "nearest" is in metres.
    pub centroids_m: Option<Vec<[f64; 3]>>,
}

/// Centroid `[x, y]` of a mask (pixel centres at integer coordinates); `None` when empty.
pub fn centroid(m: &BitMask) -> Option<[f64; 2]> {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0u64);
    for (y, x) in m.ones() {
        sx += x as f64;
        sy += y as f64;
        n += 1;
    }
    (n > 0).then(|| [sx / n as f64, sy / n as f64])
}

impl InstancePlaces {
    pub fn from_masks(visible: &[BitMask], amodal: &[BitMask]) -> InstancePlaces {
        let amodal_centroids: Vec<[f64; 2]> =
            amodal.iter().zip(visible).map(|(a, v)| centroid(a).or_else(|| centroid(v)).unwrap_or([f64::NAN; 2])).collect();
        let visible_centroids = visible.iter().zip(&amodal_centroids).map(|(v, &a)| centroid(v).unwrap_or(a)).collect();
        InstancePlaces { visible_centroids, amodal_centroids, centroids_m: None }
    }

    /// Measures "nearest" in metres between these 3-D centroids (one per instance, e.g. the
    /// `centroid_m` of [`super::instance_geometry`]); unchanged (pixels) unless all are known,
    /// since a mix of units cannot be ordered.
    pub fn with_metric_centroids(mut self, centroids: &[Option<[f64; 3]>]) -> InstancePlaces {
        if centroids.len() == self.visible_centroids.len() && centroids.iter().all(Option::is_some) {
            self.centroids_m = Some(centroids.iter().flatten().copied().collect());
        }
        self
    }

    pub fn from_instances(inst: &AmodalInstances) -> InstancePlaces {
        InstancePlaces::from_masks(&inst.visible_masks, &inst.amodal_masks)
    }

    /// The distance "nearest" orders by: metres between the 3-D centroids when known, else
    /// [`distance_px`](Self::distance_px).
    pub fn distance(&self, c: usize, t: usize) -> f64 {
        match &self.centroids_m {
            Some(m) => {
                let d = (0..3).map(|k| (m[c][k] - m[t][k]).powi(2)).sum::<f64>().sqrt();
                if d.is_finite() {
                    d
                } else {
                    f64::INFINITY
                }
            }
            None => self.distance_px(c, t),
        }
    }

    /// The 3-D distance (m) between `c` and `t`, when known.
    pub fn distance_m(&self, c: usize, t: usize) -> Option<f64> {
        self.centroids_m.as_ref().map(|_| self.distance(c, t))
    }

    /// Distance (pixels) from candidate `c`'s visible centroid to target `t`'s amodal centroid.
    pub fn distance_px(&self, c: usize, t: usize) -> f64 {
        let (a, b) = (self.visible_centroids[c], self.amodal_centroids[t]);
        let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        if d.is_finite() {
            d
        } else {
            f64::INFINITY
        }
    }
}

/// One removal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanStep {
    /// 1-based position in the removal order.
    pub order: usize,
    /// Instance index to remove.
    pub instance: usize,
    /// Image distance (pixels) to the target (see the module notes).
    pub distance_px: f64,
    /// 3-D distance (m) to the target, when "nearest" was measured in metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_m: Option<f64>,
    /// Whether it hides the target directly.
    pub occludes_target: bool,
}

/// A removal plan for one target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RetrievalPlan {
    pub target: usize,
    pub rule: Rule,
    /// Whether anything hides the target at the start.
    pub target_occluded: bool,
    /// Objects to remove, in order; empty when the target is not occluded.
    pub steps: Vec<PlanStep>,
    /// The target's transitive occluders (what the `graph` rule removes), sorted.
    pub required: Vec<usize>,
}

impl RetrievalPlan {
    /// The instances in removal order.
    pub fn order(&self) -> Vec<usize> {
        self.steps.iter().map(|s| s.instance).collect()
    }
}

fn nearest(cands: impl Iterator<Item = usize>, target: usize, places: &InstancePlaces) -> Option<usize> {
    cands.min_by(|&a, &b| places.distance(a, target).total_cmp(&places.distance(b, target)).then(a.cmp(&b)))
}

/// Plans the retrieval of `target` under `rule`.
pub fn plan_retrieval(graph: &OcclusionGraph, places: &InstancePlaces, target: usize, rule: Rule) -> Result<RetrievalPlan> {
    let n = graph.num_instances;
    if target >= n {
        bail!("target {target} is not an instance (there are {n})");
    }
    let required = graph.transitive_occluders(target);
    let direct = graph.occluders_of(target);
    let mut remaining = vec![true; n];
    let mut steps = Vec::new();
    let hidden_by = |remaining: &[bool], v: usize, dag_only: bool| {
        graph.edges.iter().any(|e| e.occludee == v && remaining[e.occluder] && e.occluder != v && !(dag_only && e.cycle_broken))
    };
    let push = |steps: &mut Vec<PlanStep>, v: usize| {
        steps.push(PlanStep {
            order: steps.len() + 1,
            instance: v,
            distance_px: places.distance_px(v, target),
            distance_m: places.distance_m(v, target),
            occludes_target: direct.contains(&v),
        });
    };
    match rule {
        Rule::Paper => {
            while hidden_by(&remaining, target, false) {
                let others = || (0..n).filter(|&v| v != target && remaining[v]);
                let pick = nearest(others().filter(|&v| !hidden_by(&remaining, v, false)), target, places)
                    .or_else(|| nearest(others().filter(|&v| !hidden_by(&remaining, v, true)), target, places))
                    .or_else(|| nearest(others().filter(|v| direct.contains(v)), target, places));
                let Some(v) = pick else { break };
                remaining[v] = false;
                push(&mut steps, v);
            }
        }
        Rule::Graph => {
            let mut left: Vec<usize> = required.clone();
            let in_set = |v: usize, left: &[usize]| left.contains(&v);
            while !left.is_empty() {
                let free = left.iter().copied().filter(|&v| !graph.dag_edges().any(|e| e.occludee == v && e.occluder != v && in_set(e.occluder, &left)));
                let pick = nearest(free, target, places).or_else(|| nearest(left.iter().copied(), target, places));
                let Some(v) = pick else { break };
                left.retain(|&u| u != v);
                remaining[v] = false;
                push(&mut steps, v);
            }
        }
    }
    Ok(RetrievalPlan { target, rule, target_occluded: !direct.is_empty(), steps, required })
}

/// The instance at pixel (`x`, `y`): the one whose visible mask holds it (the front-most: the
/// lowest layer, then the lower index), else one whose amodal mask holds it (a hidden part:
/// the deepest layer, then the lower index). An error when the point lies outside every mask.
pub fn instance_at(visible: &[BitMask], amodal: &[BitMask], layers: &[usize], x: usize, y: usize) -> Result<usize> {
    let layer = |i: usize| layers.get(i).copied().unwrap_or(0);
    if let Some((h, w)) = visible.first().map(|m| m.size()) {
        if x >= w || y >= h {
            bail!("target point ({x}, {y}) lies outside the {w}x{h} image");
        }
    }
    if let Some(i) = (0..visible.len()).filter(|&i| visible[i].get(y, x)).min_by_key(|&i| (layer(i), i)) {
        return Ok(i);
    }
    if let Some(i) = (0..amodal.len()).filter(|&i| amodal[i].get(y, x)).min_by_key(|&i| (std::cmp::Reverse(layer(i)), i)) {
        return Ok(i);
    }
    bail!("target point ({x}, {y}) lies outside every object (no visible or amodal mask of the {} instances covers it)", visible.len())
}

/// What to retrieve: an instance index, or the object at a pixel ([`instance_at`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    Index(usize),
    /// `(x, y)` in the masks' pixels.
    Point(usize, usize),
}

/// Resolves `target` and plans its retrieval over predicted instances and their graph (built
/// with [`super::graph::build_graph`], or read from a predictions file).
pub fn plan_for_instances(inst: &AmodalInstances, graph: &OcclusionGraph, target: Target, rule: Rule) -> Result<RetrievalPlan> {
    plan_for_places(inst, graph, &InstancePlaces::from_instances(inst), target, rule)
}

/// [`plan_for_instances`] with the places given (e.g. with 3-D centroids for metric "nearest").
pub fn plan_for_places(inst: &AmodalInstances, graph: &OcclusionGraph, places: &InstancePlaces, target: Target, rule: Rule) -> Result<RetrievalPlan> {
    if graph.num_instances != inst.len() {
        bail!("the occlusion graph has {} instances, the predictions {}", graph.num_instances, inst.len());
    }
    let t = match target {
        Target::Index(i) if i < inst.len() => i,
        Target::Index(i) => bail!("target {i} is not an instance: the predictions hold {} (0..{})", inst.len(), inst.len().saturating_sub(1)),
        Target::Point(x, y) => instance_at(&inst.visible_masks, &inst.amodal_masks, &graph.layers, x, y)?,
    };
    plan_retrieval(graph, places, t, rule)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::graph::tests::rect;
    use crate::scene::graph::{build_graph_from_masks, GraphOptions};

    /// C (front) hides B, B hides A (target); D is unoccluded, nearer to A than C but irrelevant.
    /// C (front) hides B, B hides A; D lies apart, unoccluded, near A in the image.
    fn chain() -> (Vec<BitMask>, Vec<BitMask>, OcclusionGraph) {
        let (h, w) = (60, 120);
        let a = rect(h, w, 20, 10, 40, 40);
        let b = rect(h, w, 20, 30, 40, 60);
        let c = rect(h, w, 20, 50, 40, 80);
        let d = rect(h, w, 45, 10, 55, 40);
        let amodal = vec![a.clone(), b.clone(), c.clone(), d.clone()];
        let visible = vec![a.and_not(&b).unwrap(), b.and_not(&c).unwrap(), c, d];
        let g = build_graph_from_masks(&visible, &amodal, None, &GraphOptions::default());
        (visible, amodal, g)
    }

    #[test]
    fn chain_plans() {
        let (visible, amodal, g) = chain();
        assert_eq!(g.layers, vec![2, 1, 0, 0]);
        let places = InstancePlaces::from_masks(&visible, &amodal);
        let p = plan_retrieval(&g, &places, 0, Rule::Graph).unwrap();
        assert_eq!(p.order(), vec![2, 1]);
        assert_eq!(p.required, vec![1, 2]);
        // The paper rule removes the nearest unoccluded object first: D (unoccluded, near A).
        let p = plan_retrieval(&g, &places, 0, Rule::Paper).unwrap();
        assert_eq!(p.order(), vec![3, 2, 1]);
        assert!(plan_retrieval(&g, &places, 2, Rule::Paper).unwrap().steps.is_empty());
        assert_eq!(instance_at(&visible, &amodal, &g.layers, 35, 30).unwrap(), 1);
        assert_eq!(instance_at(&visible, &amodal, &g.layers, 110, 5).is_err(), true);
    }

    /// With 3-D centroids "nearest" is in metres: D, near A in the image but far behind it in
    /// depth, now comes after C; a partial set of centroids keeps pixels.
    #[test]
    fn metric_nearest_uses_the_3d_centroids() {
        let (visible, amodal, g) = chain();
        let c3 = [Some([0.0, 0.0, 0.80]), Some([0.05, 0.0, 0.78]), Some([0.10, 0.0, 0.76]), Some([0.0, 0.05, 1.60])];
        let places = InstancePlaces::from_masks(&visible, &amodal).with_metric_centroids(&c3);
        let p = plan_retrieval(&g, &places, 0, Rule::Paper).unwrap();
        assert_eq!(p.order(), vec![2, 1], "C is nearer than D in metres; B is free after C");
        assert!(p.steps.iter().all(|s| s.distance_m.is_some() && s.distance_px > 0.0));
        assert!((p.steps[0].distance_m.unwrap() - (0.1f64.powi(2) + 0.04f64.powi(2)).sqrt()).abs() < 1e-12);
        let partial = InstancePlaces::from_masks(&visible, &amodal).with_metric_centroids(&[c3[0], None, c3[2], c3[3]]);
        assert!(partial.centroids_m.is_none());
        assert_eq!(plan_retrieval(&g, &partial, 0, Rule::Paper).unwrap().order(), vec![3, 2, 1]);
    }
}
