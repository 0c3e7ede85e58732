//! Occlusion-order evaluation (`uoais eval-order`): predicted occlusion graphs and retrieval
//! plans against the exact relations `uoais synth` writes ([`crate::scene::truth`]).
//!
//! Per image, predictions are matched to ground-truth instances one to one, greedily by
//! descending visible-mask IoU, pairs with IoU ≥ [`OrderOptions::match_iou`]. Ground-truth edges
//! are the relations that pass the predicted graph's own area thresholds
//! ([`crate::scene::truth::OcclusionTruth::edges`]), so that ground-truth masks given as
//! predictions reproduce them exactly.
//!
//! * **Order accuracy** (SynTable's OOACC): over ground-truth occluding pairs A → B (one
//!   direction only: mutual pairs, possible with non-convex objects, are counted apart) whose two
//!   instances are matched, the fraction where the prediction has the edge m(A) → m(B) and not
//!   m(B) → m(A). `order_accuracy_all` divides by every ground-truth pair (unmatched = wrong).
//! * **Edges**: precision = predicted edges whose two ends match a ground-truth edge of the same
//!   direction / predicted edges; recall = the same count / ground-truth edges; F = harmonic mean.
//! * **Plans**, for every occluded ground-truth object (one with a ground-truth edge into it):
//!   `graph` correct when the `graph` plan on the prediction, mapped to ground truth, is exactly
//!   the object's transitive ground-truth occluders (an unmatched target or a removal of an
//!   unmatched prediction is wrong); `paper` sufficient when its removals include all of them,
//!   `paper_extra` = its other removals. Unoccluded ground-truth objects should get empty plans
//!   (`unoccluded_empty`).

use crate::data::osd::OsdDataset;
use crate::data::uoais_sim::UoaisSimDataset;
use crate::output::json::to_instances;
use crate::output::predictions::{encode_mask, prediction_path, ImagePredictions, InstancePrediction};
use crate::scene::graph::{build_graph_from_masks, transitive_occluders, GraphOptions, OcclusionGraph};
use crate::scene::plan::{plan_retrieval, InstancePlaces, Rule};
use crate::scene::truth::{OcclusionTruth, OcclusionTruthFile};
use crate::structures::bin_mask::BinMask;
use crate::structures::BitMask;
use anyhow::{bail, Context, Result};
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// How predicted masks are perturbed when the ground truth stands in for predictions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Perturbation {
    None,
    /// Visible and amodal masks eroded by N pixels (square neighbourhood).
    Erode(usize),
    /// Visible and amodal masks dilated by N pixels (visible masks stay disjoint: a dilated pixel
    /// goes to the instance that is already visible there, else to the first to reach it).
    Dilate(usize),
    /// Only the amodal masks dilated by N pixels (blurry amodal predictions).
    AmodalDilate(usize),
    /// Each instance dropped with this probability (seeded per image).
    Drop(f64),
}

impl std::str::FromStr for Perturbation {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "none" {
            return Ok(Perturbation::None);
        }
        let (k, v) = s.split_once(':').ok_or_else(|| format!("expected none, erode:N, dilate:N, amodal-dilate:N or drop:P, got {s:?}"))?;
        let n = || v.parse::<usize>().map_err(|_| format!("{k}: expected a pixel count, got {v:?}"));
        match k {
            "erode" => Ok(Perturbation::Erode(n()?)),
            "dilate" => Ok(Perturbation::Dilate(n()?)),
            "amodal-dilate" => Ok(Perturbation::AmodalDilate(n()?)),
            "drop" => {
                let p = v.parse::<f64>().map_err(|_| format!("drop: expected a probability, got {v:?}"))?;
                if !(0.0..=1.0).contains(&p) {
                    return Err(format!("drop: {p} is not a probability"));
                }
                Ok(Perturbation::Drop(p))
            }
            _ => Err(format!("unknown perturbation {k:?} (erode, dilate, amodal-dilate, drop)")),
        }
    }
}

impl std::fmt::Display for Perturbation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Perturbation::None => write!(f, "none"),
            Perturbation::Erode(n) => write!(f, "erode:{n}"),
            Perturbation::Dilate(n) => write!(f, "dilate:{n}"),
            Perturbation::AmodalDilate(n) => write!(f, "amodal-dilate:{n}"),
            Perturbation::Drop(p) => write!(f, "drop:{p}"),
        }
    }
}

/// Where predictions come from.
#[derive(Debug, Clone)]
pub enum OrderPredictions {
    /// `DIR/<key>.json` (the graph in the file is used when it has one, unless `rebuild`).
    Dir { dir: PathBuf, rebuild: bool },
    /// The ground-truth masks, perturbed; `seed` for `Drop`.
    GroundTruth { perturb: Perturbation, seed: u64 },
}

#[derive(Debug, Clone)]
pub struct OrderOptions {
    pub graph: GraphOptions,
    /// Visible-mask IoU for a prediction to match a ground-truth instance.
    pub match_iou: f64,
    /// Use the dataset's depth image when a graph is built here.
    pub use_depth: bool,
    /// UOAIS-Sim layout: the split.
    pub split: String,
    /// Write each image's predictions, with the graph scored, to `DIR/<key>.json`.
    pub save_predictions: Option<PathBuf>,
}

impl Default for OrderOptions {
    fn default() -> Self {
        OrderOptions { graph: GraphOptions::default(), match_iou: 0.5, use_depth: true, split: "train".into(), save_predictions: None }
    }
}

/// Counts over images (and of one image).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct OrderCounts {
    pub images: usize,
    pub gt_instances: usize,
    pub pred_instances: usize,
    pub matched: usize,
    pub gt_edges: usize,
    pub pred_edges: usize,
    pub true_edges: usize,
    /// One-directional ground-truth pairs.
    pub gt_pairs: usize,
    pub mutual_gt_pairs: usize,
    pub gt_pairs_matched: usize,
    pub pairs_correct: usize,
    pub occluded_targets: usize,
    pub graph_plans_correct: usize,
    pub paper_plans_sufficient: usize,
    pub paper_extra_removals: usize,
    pub unoccluded_targets: usize,
    pub unoccluded_empty: usize,
}

impl OrderCounts {
    fn add(&mut self, o: &OrderCounts) {
        macro_rules! sum { ($($f:ident),*) => { $( self.$f += o.$f; )* } }
        sum!(images, gt_instances, pred_instances, matched, gt_edges, pred_edges, true_edges, gt_pairs, mutual_gt_pairs, gt_pairs_matched, pairs_correct,
             occluded_targets, graph_plans_correct, paper_plans_sufficient, paper_extra_removals, unoccluded_targets, unoccluded_empty);
    }
}

/// The rates derived from [`OrderCounts`] (`None` where the denominator is 0).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OrderMetrics {
    pub order_accuracy: Option<f64>,
    pub order_accuracy_all: Option<f64>,
    pub edge_precision: Option<f64>,
    pub edge_recall: Option<f64>,
    pub edge_f: Option<f64>,
    pub graph_plan_correct: Option<f64>,
    pub paper_plan_sufficient: Option<f64>,
    pub paper_extra_per_plan: Option<f64>,
    pub unoccluded_empty_plan: Option<f64>,
}

fn ratio(a: usize, b: usize) -> Option<f64> {
    (b > 0).then(|| a as f64 / b as f64)
}

impl OrderCounts {
    pub fn metrics(&self) -> OrderMetrics {
        let (p, r) = (ratio(self.true_edges, self.pred_edges), ratio(self.true_edges, self.gt_edges));
        let f = match (p, r) {
            (Some(p), Some(r)) if p + r > 0.0 => Some(2.0 * p * r / (p + r)),
            (Some(_), Some(_)) => Some(0.0),
            _ => None,
        };
        OrderMetrics {
            order_accuracy: ratio(self.pairs_correct, self.gt_pairs_matched),
            order_accuracy_all: ratio(self.pairs_correct, self.gt_pairs),
            edge_precision: p,
            edge_recall: r,
            edge_f: f,
            graph_plan_correct: ratio(self.graph_plans_correct, self.occluded_targets),
            paper_plan_sufficient: ratio(self.paper_plans_sufficient, self.occluded_targets),
            paper_extra_per_plan: ratio(self.paper_extra_removals, self.paper_plans_sufficient),
            unoccluded_empty_plan: ratio(self.unoccluded_empty, self.unoccluded_targets),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct ImageOrderResult {
    pub key: String,
    pub counts: OrderCounts,
    pub broken_cycles: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct OrderReport {
    pub root: String,
    pub layout: String,
    pub predictions: String,
    pub graph_options: GraphOptions,
    pub match_iou: f64,
    pub counts: OrderCounts,
    pub metrics: OrderMetrics,
    pub images: Vec<ImageOrderResult>,
}

/// One ground-truth image: its truth, its masks (by instance index), its depth.
pub struct GtImage {
    pub key: String,
    pub truth: OcclusionTruth,
    pub visible: Vec<BitMask>,
    pub amodal: Vec<BitMask>,
    pub depth_mm: Option<Vec<f32>>,
}

fn bin_to_bit(m: &BinMask) -> Result<BitMask> {
    Ok(BitMask::from_bytes(&m.to_full(), m.height, m.width)?)
}

fn read_depth_mm(path: &Path, unit_mm: f32) -> Result<Vec<f32>> {
    let img = image::open(path).with_context(|| format!("cannot read depth {}", path.display()))?.to_luma16();
    Ok(img.as_raw().iter().map(|&v| v as f32 * unit_mm).collect())
}

/// Reads every image of a synthetic dataset with its occlusion relations: the OSD layout
/// (`occlusion_order/` next to `annotation/`) or the UOAIS-Sim layout
/// (`annotations/occlusion_order_<split>.json`).
pub fn load_ground_truth(root: &Path, opts: &OrderOptions) -> Result<(String, Vec<GtImage>)> {
    if root.join("image_color").is_dir() {
        let ds = OsdDataset::open(root)?;
        let mut out = Vec::new();
        for s in &ds.samples {
            let tp = root.join(crate::scene::truth::OSD_DIR).join(format!("{}.json", s.name));
            let text = std::fs::read_to_string(&tp).with_context(|| format!("no occlusion relations for {} ({} is missing: write the data with `uoais synth`)", s.name, tp.display()))?;
            let truth: OcclusionTruth = serde_json::from_str(&text).with_context(|| format!("{} is not an occlusion-order file", tp.display()))?;
            let gt = s.load_gt()?;
            let n = truth.instances.len();
            let objects = gt.visible.objects();
            let mut visible = vec![BitMask::new(gt.height, gt.width); n];
            for (id, m) in &objects {
                if *id >= 1 && (*id as usize) <= n {
                    visible[*id as usize - 1] = bin_to_bit(m)?;
                }
            }
            let mut amodal = vec![BitMask::new(gt.height, gt.width); n];
            for (id, m) in &gt.amodal {
                if *id >= 1 && (*id as usize) <= n {
                    amodal[*id as usize - 1] = bin_to_bit(m)?;
                }
            }
            let depth_mm = if opts.use_depth { Some(read_depth_mm(&s.depth, 1.0)?) } else { None };
            out.push(GtImage { key: s.name.clone(), truth, visible, amodal, depth_mm });
        }
        return Ok(("osd".into(), out));
    }
    let ann = root.join("annotations");
    if ann.is_dir() {
        let ds = UoaisSimDataset::open(root, &opts.split)?;
        let tp = ann.join(crate::scene::truth::uoais_sim_file(&opts.split));
        let text = std::fs::read_to_string(&tp).with_context(|| format!("no occlusion relations ({} is missing: write the data with `uoais synth`)", tp.display()))?;
        let file: OcclusionTruthFile = serde_json::from_str(&text).with_context(|| format!("{} is not an occlusion-order file", tp.display()))?;
        let mut out = Vec::new();
        for i in 0..ds.len() {
            let rec = &ds.images[i];
            let Some(t) = file.images.iter().find(|t| t.image_id == rec.id) else { bail!("{}: no relations for image {}", tp.display(), rec.id) };
            let s = ds.get(i)?;
            let (h, w) = (s.height, s.width);
            let visible = s.instances.iter().map(|a| BitMask::from_bytes(&a.visible, h, w)).collect::<Result<Vec<_>, _>>()?;
            let amodal = s.instances.iter().map(|a| BitMask::from_bytes(&a.amodal, h, w)).collect::<Result<Vec<_>, _>>()?;
            let depth_mm = opts.use_depth.then(|| s.depth.iter().map(|&v| v as f32 * 0.1).collect());
            let key = rec.file_name.rsplit_once('.').map_or(rec.file_name.as_str(), |(k, _)| k).to_string();
            out.push(GtImage { key, truth: t.truth.clone(), visible, amodal, depth_mm });
        }
        return Ok(("uoais-sim".into(), out));
    }
    bail!("{} is neither an OSD-layout folder (image_color/) nor a UOAIS-Sim one (annotations/)", root.display())
}

/// `m` dilated by `r` pixels (square neighbourhood).
pub fn dilate(m: &BitMask, r: usize) -> BitMask {
    if r == 0 {
        return m.clone();
    }
    let (h, w) = m.size();
    let mut rows = BitMask::new(h, w);
    for (y, x) in m.ones() {
        for xx in x.saturating_sub(r)..=(x + r).min(w - 1) {
            rows.set(y, xx, true);
        }
    }
    let mut out = BitMask::new(h, w);
    for (y, x) in rows.ones() {
        for yy in y.saturating_sub(r)..=(y + r).min(h - 1) {
            out.set(yy, x, true);
        }
    }
    out
}

/// `m` eroded by `r` pixels (pixels outside the image count as background).
pub fn erode(m: &BitMask, r: usize) -> BitMask {
    if r == 0 {
        return m.clone();
    }
    let (h, w) = m.size();
    let mut full = BitMask::new(h, w);
    (0..h).for_each(|y| (0..w).for_each(|x| full.set(y, x, true)));
    let inv = full.and_not(m).unwrap_or_else(|_| BitMask::new(h, w));
    // Background beyond the border: pad by marking the border band as background too.
    let mut grown = dilate(&inv, r);
    for y in 0..h {
        for x in 0..w {
            if y < r || x < r || y + r >= h || x + r >= w {
                grown.set(y, x, true);
            }
        }
    }
    m.and_not(&grown).unwrap_or_else(|_| m.clone())
}

/// The ground truth of `g` as predictions (score 1, file order = instance order), perturbed;
/// also returns, per kept prediction, its ground-truth index.
pub fn ground_truth_predictions(g: &GtImage, perturb: Perturbation, seed: u64) -> (ImagePredictions, Vec<usize>) {
    let n = g.visible.len();
    let (h, w) = (g.truth.height, g.truth.width);
    let mut keep: Vec<usize> = (0..n).collect();
    let (mut visible, mut amodal) = (g.visible.clone(), g.amodal.clone());
    match perturb {
        Perturbation::None => {}
        Perturbation::Erode(r) => {
            visible = visible.iter().map(|m| erode(m, r)).collect();
            amodal = amodal.iter().map(|m| erode(m, r)).collect();
        }
        Perturbation::Dilate(r) => {
            let grown: Vec<BitMask> = visible.iter().map(|m| dilate(m, r)).collect();
            let mut taken = BitMask::new(h, w);
            for m in &visible {
                taken = taken.or(m).unwrap_or(taken);
            }
            let mut out = Vec::with_capacity(n);
            for (i, gm) in grown.iter().enumerate() {
                let extra = gm.and_not(&taken).unwrap_or_else(|_| BitMask::new(h, w));
                taken = taken.or(&extra).unwrap_or(taken);
                out.push(visible[i].or(&extra).unwrap_or_else(|_| visible[i].clone()));
            }
            amodal = amodal.iter().zip(&out).map(|(a, v)| dilate(a, r).or(v).unwrap_or_else(|_| a.clone())).collect();
            visible = out;
        }
        Perturbation::AmodalDilate(r) => amodal = amodal.iter().map(|m| dilate(m, r)).collect(),
        Perturbation::Drop(p) => {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ g.key.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3)));
            keep.retain(|_| rng.gen::<f64>() >= p);
        }
    }
    let to_bin = |m: &BitMask| BinMask::from_full(&m.to_bytes(), h, w);
    let instances = keep
        .iter()
        .map(|&i| {
            let (v, a) = (&visible[i], &amodal[i]);
            let inv = a.and_not(v).unwrap_or_else(|_| BitMask::new(h, w));
            let bb = bbox(a);
            InstancePrediction {
                bbox: bb,
                score: 1.0,
                occluded: inv.count() as f64 >= 0.05 * a.count().max(1) as f64,
                occlusion_score: None,
                visible_mask: encode_mask(&to_bin(v)),
                amodal_mask: encode_mask(&to_bin(a)),
                invisible_mask: None,
            }
        })
        .collect();
    let p = ImagePredictions { image: g.key.clone(), height: h, width: w, instances, foreground: None, occlusion_graph: None, geometry: None, source: None };
    (p, keep)
}

fn bbox(m: &BitMask) -> [f64; 4] {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (y, x) in m.ones() {
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    if x0 == usize::MAX {
        return [0.0; 4];
    }
    [x0 as f64, y0 as f64, (x1 + 1) as f64, (y1 + 1) as f64]
}

/// Greedy one-to-one matching by descending visible IoU ≥ `thresh`: `pred → gt`.
pub fn match_instances(pred: &[BitMask], gt: &[BitMask], thresh: f64) -> Vec<Option<usize>> {
    let mut cand = Vec::new();
    for (i, p) in pred.iter().enumerate() {
        let pc = p.count();
        for (j, g) in gt.iter().enumerate() {
            let inter = p.and_count(g);
            if inter == 0 {
                continue;
            }
            let iou = inter as f64 / (pc + g.count() - inter) as f64;
            if iou >= thresh {
                cand.push((iou, i, j));
            }
        }
    }
    cand.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut out = vec![None; pred.len()];
    let mut used = vec![false; gt.len()];
    for (_, i, j) in cand {
        if out[i].is_none() && !used[j] {
            out[i] = Some(j);
            used[j] = true;
        }
    }
    out
}

/// Scores one image's predicted graph against its ground truth.
pub fn score_image(g: &GtImage, pred_visible: &[BitMask], pred_amodal: &[BitMask], graph: &OcclusionGraph, opts: &OrderOptions) -> OrderCounts {
    let n_gt = g.visible.len();
    let n_pred = pred_visible.len();
    let m = match_instances(pred_visible, &g.visible, opts.match_iou);
    let mut gt_to_pred = vec![None; n_gt];
    for (i, j) in m.iter().enumerate() {
        if let Some(j) = *j {
            gt_to_pred[j] = Some(i);
        }
    }
    let gt_edges = g.truth.edges(&opts.graph);
    let has_gt = |a: usize, b: usize| gt_edges.contains(&(a, b));
    let mut c = OrderCounts { images: 1, gt_instances: n_gt, pred_instances: n_pred, matched: m.iter().flatten().count(), gt_edges: gt_edges.len(), pred_edges: graph.edges.len(), ..Default::default() };
    for e in &graph.edges {
        if let (Some(Some(a)), Some(Some(b))) = (m.get(e.occluder), m.get(e.occludee)) {
            if has_gt(*a, *b) {
                c.true_edges += 1;
            }
        }
    }
    for &(a, b) in &gt_edges {
        if has_gt(b, a) {
            c.mutual_gt_pairs += 1; // counted once per direction; halved below
            continue;
        }
        c.gt_pairs += 1;
        if let (Some(pa), Some(pb)) = (gt_to_pred[a], gt_to_pred[b]) {
            c.gt_pairs_matched += 1;
            if graph.has_edge(pa, pb) && !graph.has_edge(pb, pa) {
                c.pairs_correct += 1;
            }
        }
    }
    c.mutual_gt_pairs /= 2;
    let places = InstancePlaces::from_masks(pred_visible, pred_amodal);
    for t in 0..n_gt {
        let required = transitive_occluders(n_gt, gt_edges.iter().copied(), t);
        let pt = gt_to_pred[t];
        if required.is_empty() {
            c.unoccluded_targets += 1;
            if let Some(pt) = pt {
                if plan_retrieval(graph, &places, pt, Rule::Graph).is_ok_and(|p| p.steps.is_empty()) {
                    c.unoccluded_empty += 1;
                }
            }
            continue;
        }
        c.occluded_targets += 1;
        let Some(pt) = pt else { continue };
        let mapped = |rule: Rule| -> Option<Vec<Option<usize>>> { plan_retrieval(graph, &places, pt, rule).ok().map(|p| p.order().iter().map(|&i| m[i]).collect()) };
        if let Some(gp) = mapped(Rule::Graph) {
            let mut set: Vec<usize> = gp.iter().flatten().copied().collect();
            set.sort_unstable();
            if gp.iter().all(|x| x.is_some()) && set == required {
                c.graph_plans_correct += 1;
            }
        }
        if let Some(pp) = mapped(Rule::Paper) {
            let got: Vec<usize> = pp.iter().flatten().copied().collect();
            if required.iter().all(|r| got.contains(r)) {
                c.paper_plans_sufficient += 1;
                c.paper_extra_removals += pp.len() - required.len();
            }
        }
    }
    c
}

/// Evaluates a whole dataset.
pub fn evaluate_order(root: &Path, preds: &OrderPredictions, opts: &OrderOptions) -> Result<OrderReport> {
    let (layout, images) = load_ground_truth(root, opts)?;
    let mut total = OrderCounts::default();
    let mut rows = Vec::new();
    for g in &images {
        let (p, file_graph) = match preds {
            OrderPredictions::Dir { dir, rebuild } => {
                let path = prediction_path(dir, &g.key);
                if !path.is_file() {
                    bail!("no predictions for image {} ({} is missing)", g.key, path.display());
                }
                let p = ImagePredictions::read(&path)?;
                let graph = if *rebuild { None } else { p.occlusion_graph.clone() };
                (p, graph)
            }
            OrderPredictions::GroundTruth { perturb, seed } => (ground_truth_predictions(g, *perturb, *seed).0, None),
        };
        if (p.height, p.width) != (g.truth.height, g.truth.width) {
            bail!("predictions of {} are {}x{} (WxH), the image is {}x{}", g.key, p.width, p.height, g.truth.width, g.truth.height);
        }
        let inst = to_instances(&p).with_context(|| format!("cannot decode the predictions of {}", g.key))?;
        let graph = match file_graph.filter(|gr| gr.num_instances == inst.len()) {
            Some(gr) => gr,
            None => build_graph_from_masks(&inst.visible_masks, &inst.amodal_masks, g.depth_mm.as_deref(), &opts.graph),
        };
        let c = score_image(g, &inst.visible_masks, &inst.amodal_masks, &graph, opts);
        if let Some(dir) = &opts.save_predictions {
            let mut p = p.clone();
            p.occlusion_graph = Some(graph.clone());
            p.write(&prediction_path(dir, &g.key))?;
        }
        total.add(&c);
        rows.push(ImageOrderResult { key: g.key.clone(), counts: c, broken_cycles: graph.broken_cycles.len() });
    }
    let predictions = match preds {
        OrderPredictions::Dir { dir, .. } => dir.display().to_string(),
        OrderPredictions::GroundTruth { perturb, .. } => format!("ground truth ({perturb})"),
    };
    Ok(OrderReport {
        root: root.display().to_string(),
        layout,
        predictions,
        graph_options: opts.graph,
        match_iou: opts.match_iou,
        metrics: total.metrics(),
        counts: total,
        images: rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morphology() {
        let mut m = BitMask::new(10, 10);
        m.set(5, 5, true);
        let d = dilate(&m, 2);
        assert_eq!(d.count(), 25);
        assert_eq!(erode(&d, 2).count(), 1);
        assert_eq!(erode(&d, 3).count(), 0);
        assert_eq!("erode:2".parse::<Perturbation>().unwrap(), Perturbation::Erode(2));
        assert!("drop:2".parse::<Perturbation>().is_err());
    }
}
