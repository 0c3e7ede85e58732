//! Visible-mask evaluation of one image (`eval_visible_on_OSD` / `eval_visible_on_OCID`,
//! EVALUATION.md §2).

use super::image::ImagePred;
use crate::structures::bin_mask::LabelMap;
use super::prf::{match_and_score, Object, PrfDebug, PrfMetrics};
use super::quirks::Quirks;

#[derive(Debug, Clone)]
pub struct VisibleResult {
    pub metrics: PrfMetrics,
    /// `(gt_label, pred_label)`.
    pub assignments: Vec<(u32, u32)>,
    /// This image's mIoU term.
    pub miou: f64,
    /// Number of GT labels.
    pub num_inst_all: usize,
    /// Number of matched pairs.
    pub num_inst_mat: usize,
    pub debug: PrfDebug,
}

/// Paints the prediction label image: instance i gets label i + 1, later (lower-scoring)
/// instances overwrite earlier ones, instances the CG-Net filter removed are skipped.
pub fn paint_prediction(pred: &ImagePred) -> LabelMap {
    let kept = pred.kept(|p| &p.visible);
    let mut map = LabelMap::zeros(pred.height, pred.width);
    for (i, inst) in pred.instances.iter().enumerate() {
        if kept[i] {
            map.paint(&inst.visible, i as u32 + 1);
        }
    }
    map
}

/// Scores a painted prediction label image against a GT label image (0 = background).
pub fn eval_visible(gt: &LabelMap, pred: &LabelMap, quirks: Quirks) -> VisibleResult {
    let g = gt.objects();
    let p = pred.objects();
    let go: Vec<Object> = g.iter().map(|(l, m)| Object { label: *l, mask: m }).collect();
    let po: Vec<Object> = p.iter().map(|(l, m)| Object { label: *l, mask: m }).collect();
    let r = match_and_score(&go, &po, pred.foreground_count(), gt.foreground_count(), quirks);
    let (mut sp, mut sg, mut so) = (0u64, 0u64, 0u64);
    for &(i, j) in &r.matched {
        sp += p[j].1.count();
        sg += g[i].1.count();
        so += p[j].1.and_count(&g[i].1);
    }
    let union = sp + sg - so;
    let miou = if union > 0 { so as f64 / union as f64 } else { 0.0 };
    VisibleResult {
        metrics: r.metrics,
        num_inst_mat: r.assignments.len(),
        assignments: r.assignments,
        miou,
        num_inst_all: g.len(),
        debug: r.debug,
    }
}
