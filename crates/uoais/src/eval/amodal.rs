//! Amodal, invisible-mask and occlusion-classification evaluation of one image
//! (`eval_amodal_occ_on_OSD`, EVALUATION.md §6).

use super::boundary::{boundary_overlap, seg2bmap, Boundary};
use super::image::ImagePred;
use crate::data::ground_truth::ImageGt;
use crate::structures::bin_mask::BinMask;
use super::prf::{match_and_score, Object, PrfDebug, PrfMetrics};
use super::quirks::Quirks;
use serde::Serialize;

/// The message of the official failure on an image without GT amodal masks.
pub const NO_AMODAL_GT: &str = "ValueError: need at least one array to stack";

#[derive(Debug, Clone)]
pub struct AmodalResult {
    pub metrics: PrfMetrics,
    /// `(gt_id, pred_label)`.
    pub assignments: Vec<(u32, u32)>,
    /// This image's amodal mIoU term.
    pub mask_ious: f64,
    pub debug: PrfDebug,
}

/// Which of the four per-image rules of §6.3 applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OcclusionBranch {
    BothPositive,
    PredZero,
    GtZero,
    BothZero,
}

/// This image's contribution to each invisible-mask accumulator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OcclusionMetrics {
    pub branch: OcclusionBranch,
    pub occ_ious: f64,
    pub pre_occ: f64,
    pub rec_occ: f64,
    pub f_occ: f64,
    pub pre_bou: f64,
    pub rec_bou: f64,
    pub f_bou: f64,
    pub occ_over_75_rate: f64,
}

impl OcclusionMetrics {
    pub const KEYS: [&'static str; 8] = ["occ_ious", "pre_occ", "rec_occ", "f_occ", "pre_bou", "rec_bou", "f_bou", "occ_over_75_rate"];

    pub fn values(&self) -> [f64; 8] {
        [self.occ_ious, self.pre_occ, self.rec_occ, self.f_occ, self.pre_bou, self.rec_bou, self.f_bou, self.occ_over_75_rate]
    }
}

/// Occlusion-classification counts (summed over a dataset before the rates are taken).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct OcclusionCounts {
    pub num_correct: u64,
    pub num_inst_mat: u64,
    pub num_inst_all_pred: u64,
    pub num_inst_all_gt: u64,
    pub num_inst_occ_pred: u64,
    pub num_inst_occ_mat: u64,
    pub num_occ_over75: u64,
}

/// ACC / P / R / F of the occlusion classification, in percent (§6.4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OcclusionRates {
    pub occ_cls_acc: f64,
    pub occ_cls_pre: f64,
    pub occ_cls_rec: f64,
    pub occ_cls_f: f64,
}

impl OcclusionCounts {
    pub fn add(&mut self, o: &OcclusionCounts) {
        self.num_correct += o.num_correct;
        self.num_inst_mat += o.num_inst_mat;
        self.num_inst_all_pred += o.num_inst_all_pred;
        self.num_inst_all_gt += o.num_inst_all_gt;
        self.num_inst_occ_pred += o.num_inst_occ_pred;
        self.num_inst_occ_mat += o.num_inst_occ_mat;
        self.num_occ_over75 += o.num_occ_over75;
    }

    pub fn rates(&self) -> OcclusionRates {
        let pct = |n: u64, d: u64| if d > 0 { n as f64 / d as f64 * 100.0 } else { 0.0 };
        let p = pct(self.num_correct, self.num_inst_all_pred);
        let r = pct(self.num_correct, self.num_inst_all_gt);
        OcclusionRates {
            occ_cls_acc: pct(self.num_correct, self.num_inst_mat),
            occ_cls_pre: p,
            occ_cls_rec: r,
            occ_cls_f: if p + r > 0.0 { (2.0 * p * r) / (p + r) } else { 0.0 },
        }
    }
}

/// The per-image locals of the official loop, for debugging.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Intermediates {
    pub num_pred: u64,
    pub num_gt: u64,
    pub num_inst_occ_prd_img: u64,
    pub all_occ_pred: u64,
    pub all_bou_pred: u64,
    pub all_occ_gt: u64,
    pub all_bou_gt: u64,
    pub assign_amodal_pred: u64,
    pub assign_visible_pred: u64,
    pub assign_amodal_gt: u64,
    pub assign_amodal_overlap: u64,
    pub assign_occ_pred: u64,
    pub assign_occ_gt: u64,
    pub assign_occ_overlap: u64,
    pub occ_bou_pre: u64,
    pub occ_bou_rec: u64,
    pub num_occ_over75_img: u64,
}

#[derive(Debug, Clone)]
pub struct AmodalOcclusionResult {
    pub amodal: AmodalResult,
    pub occlusion: OcclusionMetrics,
    pub counts: OcclusionCounts,
    pub intermediates: Intermediates,
}

/// `multilabel_amodal_metrics(preds, annos)` alone (also defined for an empty GT stack).
/// `kept` lists the instance indices of the prediction layers, ascending.
pub fn amodal_metrics(gt: &ImageGt, pred: &ImagePred, kept: &[usize], quirks: Quirks) -> AmodalResult {
    let empty = BinMask::empty(gt.height, gt.width);
    // GT: sorted distinct ids of the non-empty layers; the mask of an id is its first layer.
    let mut gt_ids: Vec<u32> = gt.amodal.iter().filter(|(id, m)| *id != 0 && !m.is_empty()).map(|(id, _)| *id).collect();
    gt_ids.sort_unstable();
    gt_ids.dedup();
    let gt_objs: Vec<Object> = gt_ids
        .iter()
        .map(|&id| Object { label: id, mask: gt.amodal.iter().find(|(i, m)| *i == id && !m.is_empty()).map(|(_, m)| m).unwrap_or(&empty) })
        .collect();
    let gt_area: u64 = gt.amodal.iter().filter(|(id, _)| *id != 0).map(|(_, m)| m.count()).sum();

    // Prediction: labels k + 1 of the non-empty kept layers, sorted.
    let labels: Vec<u32> = kept.iter().filter(|&&k| !pred.instances[k].amodal.is_empty()).map(|&k| k as u32 + 1).collect();
    let pred_objs: Vec<Object> = labels
        .iter()
        .enumerate()
        .map(|(j, &label)| {
            let mask = if quirks.official() {
                // Official: layer j is compared with the j-th present label, which is its own
                // label only while no earlier kept layer is empty (README §7.6).
                let layer = kept[j];
                if layer as u32 + 1 == label {
                    &pred.instances[layer].amodal
                } else {
                    &empty
                }
            } else {
                &pred.instances[label as usize - 1].amodal
            };
            Object { label, mask }
        })
        .collect();
    let pred_area: u64 = kept.iter().map(|&k| pred.instances[k].amodal.count()).sum();

    let r = match_and_score(&gt_objs, &pred_objs, pred_area, gt_area, quirks);
    // mIoU uses the masks by label (correct in both modes).
    let (mut sp, mut sg, mut so) = (0u64, 0u64, 0u64);
    for &(g, p) in &r.assignments {
        let a = &pred.instances[p as usize - 1].amodal;
        let t = first_layer(gt, g).unwrap_or(&empty);
        sp += a.count();
        sg += t.count();
        so += a.and_count(t);
    }
    let union = sp + sg - so;
    AmodalResult {
        metrics: r.metrics,
        assignments: r.assignments,
        mask_ious: if union > 0 { so as f64 / union as f64 } else { 0.0 },
        debug: r.debug,
    }
}

fn first_layer(gt: &ImageGt, id: u32) -> Option<&BinMask> {
    gt.amodal.iter().find(|(i, m)| *i == id && !m.is_empty()).map(|(_, m)| m)
}

/// The whole per-image amodal / invisible / classification evaluation. Official mode fails on
/// an image without GT amodal masks, as the official code does (`Err` with [`NO_AMODAL_GT`]).
pub fn eval_amodal_occlusion(gt: &ImageGt, pred: &ImagePred, quirks: Quirks) -> Result<AmodalOcclusionResult, &'static str> {
    if quirks.official() && gt.amodal.is_empty() {
        return Err(NO_AMODAL_GT);
    }
    let keep = pred.kept(|p| &p.amodal);
    let kept: Vec<usize> = (0..pred.instances.len()).filter(|&k| keep[k]).collect();
    let amodal = amodal_metrics(gt, pred, &kept, quirks);
    let n = pred.instances.len();

    // Predicted invisible region and occlusion class of every instance.
    let occ: Vec<BinMask> = pred
        .instances
        .iter()
        .map(|p| if quirks.official() { p.amodal.xor(&p.visible) } else { p.amodal.and_not(&p.visible) })
        .collect();
    let cls: Vec<bool> = pred
        .instances
        .iter()
        .zip(&occ)
        .map(|(p, o)| p.occluded.unwrap_or_else(|| o.count() as f64 / p.amodal.count() as f64 >= 0.05))
        .collect();

    let mut im = Intermediates::default();
    for &k in &kept {
        // Official: `int(layer.max()) - 1` is -1 for an empty layer, i.e. the last instance.
        let idx = if quirks.official() && pred.instances[k].amodal.is_empty() { n - 1 } else { k };
        if cls[idx] {
            im.num_inst_occ_prd_img += 1;
            im.all_occ_pred += occ[idx].count();
            im.all_bou_pred += seg2bmap(&occ[idx]).count();
        }
    }
    for (_, m) in &gt.occluded {
        im.all_occ_gt += m.count();
        im.all_bou_gt += seg2bmap(m).count();
    }
    let mut counts = OcclusionCounts {
        num_inst_mat: amodal.assignments.len() as u64,
        num_inst_all_pred: kept.len() as u64,
        num_inst_all_gt: gt.amodal.len() as u64,
        num_inst_occ_pred: im.num_inst_occ_prd_img,
        ..Default::default()
    };
    let empty = BinMask::empty(gt.height, gt.width);
    for &(g, p) in &amodal.assignments {
        let k = p as usize - 1;
        let inst = &pred.instances[k];
        let t = first_layer(gt, g).unwrap_or(&empty);
        im.assign_amodal_pred += inst.amodal.count();
        im.assign_visible_pred += inst.visible.count();
        im.assign_amodal_gt += t.count();
        im.assign_amodal_overlap += inst.amodal.and_count(t);
        let occ_pred = &occ[k];
        let gt_occ = gt.occlusion_of(g);
        let (cls_gt, cls_pred) = (gt_occ.is_some(), cls[k]);
        if quirks.official() || cls_pred {
            im.assign_occ_pred += occ_pred.count();
        }
        counts.num_correct += (cls_pred == cls_gt) as u64;
        counts.num_inst_occ_mat += (cls_pred && cls_gt) as u64;
        let Some(occ_gt) = gt_occ else { continue };
        if !cls_pred {
            if !quirks.official() {
                im.assign_occ_gt += occ_gt.count();
            }
            continue;
        }
        im.assign_occ_gt += occ_gt.count();
        let ov = occ_pred.and_count(occ_gt);
        im.assign_occ_overlap += ov;
        let pre = ov as f64 / occ_pred.count() as f64;
        let rec = ov as f64 / occ_gt.count() as f64;
        let f = if pre + rec > 0.0 { (2.0 * pre * rec) / (pre + rec) } else { 0.0 };
        if f > 0.75 {
            im.num_occ_over75_img += 1;
        }
        let (bp, br) = boundary_overlap(&Boundary::of(occ_pred), &Boundary::of(occ_gt));
        im.occ_bou_pre += bp;
        im.occ_bou_rec += br;
    }
    counts.num_occ_over75 = im.num_occ_over75_img;
    im.num_pred = im.num_inst_occ_prd_img;
    im.num_gt = gt.occluded.len() as u64;

    let union = im.assign_occ_pred + im.assign_occ_gt - im.assign_occ_overlap;
    let occ_ious = if union > 0 { im.assign_occ_overlap as f64 / union as f64 } else { 0.0 };
    let ratio = |a: u64, b: u64| if b > 0 { a as f64 / b as f64 } else { 0.0 };
    let harmonic = |p: f64, r: f64| if p + r > 0.0 { (2.0 * p * r) / (p + r) } else { 0.0 };
    let occlusion = match (im.num_pred, im.num_gt) {
        (0, 0) => OcclusionMetrics {
            branch: OcclusionBranch::BothZero,
            occ_ious,
            pre_occ: 1.0,
            rec_occ: 1.0,
            f_occ: 1.0,
            pre_bou: 1.0,
            rec_bou: 1.0,
            f_bou: 1.0,
            occ_over_75_rate: 1.0,
        },
        (0, _) => OcclusionMetrics::one_sided(OcclusionBranch::PredZero, occ_ious, 1.0, 0.0),
        (_, 0) => OcclusionMetrics::one_sided(OcclusionBranch::GtZero, occ_ious, 0.0, 1.0),
        _ => {
            let (po, ro) = (ratio(im.assign_occ_overlap, im.all_occ_pred), ratio(im.assign_occ_overlap, im.all_occ_gt));
            let (pb, rb) = (ratio(im.occ_bou_pre, im.all_bou_pred), ratio(im.occ_bou_rec, im.all_bou_gt));
            OcclusionMetrics {
                branch: OcclusionBranch::BothPositive,
                occ_ious,
                pre_occ: po,
                rec_occ: ro,
                f_occ: harmonic(po, ro),
                pre_bou: pb,
                rec_bou: rb,
                f_bou: harmonic(pb, rb),
                occ_over_75_rate: im.num_occ_over75_img as f64 / im.num_gt as f64,
            }
        }
    };
    Ok(AmodalOcclusionResult { amodal, occlusion, counts, intermediates: im })
}

impl OcclusionMetrics {
    fn one_sided(branch: OcclusionBranch, occ_ious: f64, p: f64, r: f64) -> OcclusionMetrics {
        OcclusionMetrics { branch, occ_ious, pre_occ: p, rec_occ: r, f_occ: 0.0, pre_bou: p, rec_bou: r, f_bou: 0.0, occ_over_75_rate: 0.0 }
    }
}
