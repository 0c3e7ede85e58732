//! The occlusion decision per instance (spec §8.6, §9 stage 2).

use crate::structures::bitmask::BitMask;

/// From the classifier's softmax: label = argmax (the first maximum on a tie, i.e. "not
/// occluded"), score = max probability.
pub fn from_probs(probs: &[[f32; 2]]) -> (Vec<bool>, Vec<f32>) {
    probs.iter().map(|p| (p[1] > p[0], p[0].max(p[1]))).unzip()
}

/// Without an occlusion head: occluded unless |visible| / |amodal| > 0.95. An empty amodal mask
/// gives NaN (→ occluded) or +inf (→ not occluded), as in the reference's float division.
pub fn from_area_ratio(visible: &[BitMask], amodal: &[BitMask]) -> Vec<bool> {
    visible
        .iter()
        .zip(amodal)
        .map(|(v, a)| {
            let ratio = v.count() as f64 / a.count() as f64;
            // Written so that NaN counts as occluded, as `not (ratio > 0.95)` does.
            ratio.partial_cmp(&0.95) != Some(std::cmp::Ordering::Greater)
        })
        .collect()
}
