//! Dataset-level aggregation exactly as `eval_on_OSD.py` / `eval_on_OCID.py` aggregate:
//! every per-image value is summed sequentially in image order and divided by the number of
//! images; the occlusion-classification counts are summed and turned into rates at the end.

use super::amodal::{AmodalOcclusionResult, OcclusionCounts, OcclusionMetrics};
use super::json::{float_dict, num, plain};
use super::prf::PrfMetrics;
use super::visible::VisibleResult;
use serde_json::{json, Value};

/// Running sums of the visible evaluation.
#[derive(Debug, Clone, Default)]
pub struct VisibleSum {
    pub images: usize,
    pub result: [f64; 10],
    pub miou: f64,
    pub num_inst_all: u64,
    pub num_inst_mat: u64,
}

impl VisibleSum {
    pub fn add(&mut self, r: &VisibleResult) {
        self.images += 1;
        for (s, v) in self.result.iter_mut().zip(r.metrics.values()) {
            *s += v;
        }
        self.miou += r.miou;
        self.num_inst_all += r.num_inst_all as u64;
        self.num_inst_mat += r.num_inst_mat as u64;
    }

    /// Averaged metrics in the official key order.
    pub fn mean(&self) -> [f64; 10] {
        self.result.map(|s| s / self.images as f64)
    }

    pub fn miou(&self) -> f64 {
        self.miou / self.images as f64
    }

    pub fn to_json(&self) -> Value {
        json!({
            "result": float_dict(&PrfMetrics::KEYS, &self.mean()),
            "miou": num(self.miou()),
            "num_inst_all": self.num_inst_all,
            "num_inst_mat": self.num_inst_mat,
        })
    }
}

/// Running sums of the amodal / invisible / classification evaluation.
#[derive(Debug, Clone, Default)]
pub struct AmodalSum {
    pub images: usize,
    pub result: [f64; 10],
    pub mask_ious: f64,
    pub occlusion: [f64; 8],
    pub counts: OcclusionCounts,
}

impl AmodalSum {
    pub fn add(&mut self, r: &AmodalOcclusionResult) {
        self.images += 1;
        for (s, v) in self.result.iter_mut().zip(r.amodal.metrics.values()) {
            *s += v;
        }
        self.mask_ious += r.amodal.mask_ious;
        for (s, v) in self.occlusion.iter_mut().zip(r.occlusion.values()) {
            *s += v;
        }
        self.counts.add(&r.counts);
    }

    pub fn mean(&self) -> [f64; 10] {
        self.result.map(|s| s / self.images as f64)
    }

    pub fn mask_ious(&self) -> f64 {
        self.mask_ious / self.images as f64
    }

    pub fn occlusion_mean(&self) -> [f64; 8] {
        self.occlusion.map(|s| s / self.images as f64)
    }

    /// `amodal`, `occlusion` and `occlusion_classification` blocks of `dataset_expected.json`.
    pub fn to_json(&self) -> (Value, Value, Value) {
        let amodal = json!({ "result": float_dict(&PrfMetrics::KEYS, &self.mean()), "mask_ious": num(self.mask_ious()) });
        let occlusion = float_dict(&OcclusionMetrics::KEYS, &self.occlusion_mean());
        let mut cls = plain(&self.counts);
        if let (Value::Object(m), Value::Object(r)) = (&mut cls, plain(&self.counts.rates())) {
            m.extend(r);
        }
        (amodal, occlusion, cls)
    }
}
