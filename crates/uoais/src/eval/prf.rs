//! Overlap and boundary precision / recall / F on matched objects — `multilabel_metrics` and
//! `multilabel_amodal_metrics` of `eval/compute_PRF.py` (EVALUATION.md §3, §6.2).

use super::boundary::{boundary_overlap, Boundary};
use crate::structures::bin_mask::BinMask;
use super::munkres;
use super::quirks::Quirks;
use serde::Serialize;

/// The official threshold of "detected" objects (strict `F > 0.75`).
pub const OBJ_DETECT_THRESHOLD: f64 = 0.75;

/// The metrics dict of `multilabel_metrics` (names as in the official code).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PrfMetrics {
    #[serde(rename = "Objects F-measure")]
    pub objects_f: f64,
    #[serde(rename = "Objects Precision")]
    pub objects_p: f64,
    #[serde(rename = "Objects Recall")]
    pub objects_r: f64,
    #[serde(rename = "Boundary F-measure")]
    pub boundary_f: f64,
    #[serde(rename = "Boundary Precision")]
    pub boundary_p: f64,
    #[serde(rename = "Boundary Recall")]
    pub boundary_r: f64,
    pub obj_detected: usize,
    pub obj_detected_075: usize,
    pub obj_gt: usize,
    /// F@.75.
    pub obj_detected_075_percentage: f64,
}

impl PrfMetrics {
    /// The values in the official key order, for averaging.
    pub fn values(&self) -> [f64; 10] {
        [
            self.objects_f,
            self.objects_p,
            self.objects_r,
            self.boundary_f,
            self.boundary_p,
            self.boundary_r,
            self.obj_detected as f64,
            self.obj_detected_075 as f64,
            self.obj_gt as f64,
            self.obj_detected_075_percentage,
        ]
    }

    pub const KEYS: [&'static str; 10] = [
        "Objects F-measure",
        "Objects Precision",
        "Objects Recall",
        "Boundary F-measure",
        "Boundary Precision",
        "Boundary Recall",
        "obj_detected",
        "obj_detected_075",
        "obj_gt",
        "obj_detected_075_percentage",
    ];

    /// The early returns of §3.1 (`None` when both sides have objects).
    fn edge_case(num_pred: usize, num_gt: usize) -> Option<PrfMetrics> {
        let (p, r, f, f75) = match (num_pred, num_gt) {
            (0, 0) => (1.0, 1.0, 1.0, 1.0),
            (0, _) => (1.0, 0.0, 0.0, 0.0),
            (_, 0) => (0.0, 1.0, 0.0, 0.0),
            _ => return None,
        };
        Some(PrfMetrics {
            objects_f: f,
            objects_p: p,
            objects_r: r,
            boundary_f: f,
            boundary_p: p,
            boundary_r: r,
            obj_detected: num_pred,
            obj_detected_075: 0,
            obj_gt: num_gt,
            obj_detected_075_percentage: f75,
        })
    }
}

/// Internals, for debugging against the fixtures' `debug` block.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PrfDebug {
    pub labels_gt: Vec<u32>,
    pub labels_pred: Vec<u32>,
    #[serde(rename = "F")]
    pub f: Vec<Vec<f64>>,
    pub true_positives: Vec<Vec<f64>>,
    pub boundary_tp: Vec<Vec<[f64; 2]>>,
    pub boundary_prec_denom: Option<f64>,
    pub boundary_rec_denom: Option<f64>,
}

#[derive(Debug, Clone)]
pub struct PrfResult {
    pub metrics: PrfMetrics,
    /// Matched `(gt_label, pred_label)` pairs in GT-label order.
    pub assignments: Vec<(u32, u32)>,
    /// Matched `(gt_index, pred_index)` into the object lists that were passed in.
    pub matched: Vec<(usize, usize)>,
    pub debug: PrfDebug,
}

/// One object of either side: its label and mask (the mask may be empty only on the
/// prediction side of the amodal metric, through the official misalignment).
pub struct Object<'a> {
    pub label: u32,
    pub mask: &'a BinMask,
}

/// The shared body of both official functions. `pred_area` / `gt_area` are the Overlap P/R
/// denominators (non-zero pixels of the prediction / GT; summed per layer for amodal stacks).
pub fn match_and_score(gt: &[Object], pred: &[Object], pred_area: u64, gt_area: u64, quirks: Quirks) -> PrfResult {
    let labels_gt: Vec<u32> = gt.iter().map(|o| o.label).collect();
    let labels_pred: Vec<u32> = pred.iter().map(|o| o.label).collect();
    if let Some(metrics) = PrfMetrics::edge_case(pred.len(), gt.len()) {
        let (ng, np) = (gt.len(), pred.len());
        let debug = PrfDebug {
            labels_gt,
            labels_pred,
            f: vec![vec![0.0; np]; ng],
            true_positives: vec![vec![0.0; np]; ng],
            boundary_tp: vec![vec![[0.0; 2]; np]; ng],
            boundary_prec_denom: None,
            boundary_rec_denom: None,
        };
        return PrfResult { metrics, assignments: Vec::new(), matched: Vec::new(), debug };
    }
    let (ng, np) = (gt.len(), pred.len());
    let gb: Vec<Boundary> = gt.iter().map(|o| Boundary::of(o.mask)).collect();
    let pb: Vec<Boundary> = pred.iter().map(|o| Boundary::of(o.mask)).collect();
    let g_area: Vec<u64> = gt.iter().map(|o| o.mask.count()).collect();
    let p_area: Vec<u64> = pred.iter().map(|o| o.mask.count()).collect();

    let mut f = vec![0.0f64; ng * np];
    let mut tp = vec![0u64; ng * np];
    let mut btp = vec![(0u64, 0u64); ng * np];
    for i in 0..ng {
        for j in 0..np {
            let t = gt[i].mask.and_count(pred[j].mask);
            tp[i * np + j] = t;
            let prec = t as f64 / p_area[j] as f64;
            let rec = t as f64 / g_area[i] as f64;
            if prec + rec > 0.0 {
                f[i * np + j] = (2.0 * prec * rec) / (prec + rec);
            }
            btp[i * np + j] = boundary_overlap(&pb[j], &gb[i]);
        }
    }
    let bp_denom: f64 = pb.iter().map(|b| b.len() as f64).sum();
    let br_denom: f64 = gb.iter().map(|b| b.len() as f64).sum();

    let fmax = f.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let cost: Vec<f64> = f.iter().map(|&v| fmax - v).collect();
    let matched = munkres::compute(&cost, ng, np);

    let detected = matched.iter().filter(|&&(i, j)| f[i * np + j] > OBJ_DETECT_THRESHOLD).count();
    let sum_tp: f64 = matched.iter().map(|&(i, j)| tp[i * np + j] as f64).sum();
    let precision = sum_tp / pred_area as f64;
    let recall = sum_tp / gt_area as f64;
    let sum_bp: f64 = matched.iter().map(|&(i, j)| btp[i * np + j].0 as f64).sum();
    let sum_br: f64 = matched.iter().map(|&(i, j)| btp[i * np + j].1 as f64).sum();
    let (mut bprec, mut brec) = (sum_bp / bp_denom, sum_br / br_denom);
    if !quirks.official() {
        // Corrected: no boundary pixel at all (full-image masks) scores 0, not NaN.
        if bp_denom == 0.0 {
            bprec = 0.0;
        }
        if br_denom == 0.0 {
            brec = 0.0;
        }
    }
    let metrics = PrfMetrics {
        objects_f: harmonic_nan0(precision, recall),
        objects_p: precision,
        objects_r: recall,
        boundary_f: harmonic_nan0(bprec, brec),
        boundary_p: bprec,
        boundary_r: brec,
        obj_detected: np,
        obj_detected_075: detected,
        obj_gt: ng,
        obj_detected_075_percentage: detected as f64 / ng as f64,
    };
    let rows = |v: &dyn Fn(usize) -> f64| (0..ng).map(|i| (0..np).map(|j| v(i * np + j)).collect()).collect();
    let debug = PrfDebug {
        labels_gt,
        labels_pred,
        f: rows(&|k| f[k]),
        true_positives: rows(&|k| tp[k] as f64),
        boundary_tp: (0..ng).map(|i| (0..np).map(|j| [btp[i * np + j].0 as f64, btp[i * np + j].1 as f64]).collect()).collect(),
        boundary_prec_denom: Some(bp_denom),
        boundary_rec_denom: Some(br_denom),
    };
    let assignments = matched.iter().map(|&(i, j)| (gt[i].label, pred[j].label)).collect();
    PrfResult { metrics, assignments, matched, debug }
}

/// `2PR/(P+R)` with NaN replaced by 0, as the official code does for the F-measures.
pub fn harmonic_nan0(p: f64, r: f64) -> f64 {
    let f = (2.0 * p * r) / (p + r);
    if f.is_nan() {
        0.0
    } else {
        f
    }
}
