//! The multi-level ROI pooler (detectron2 `ROIPooler`; adet's `BBOXROIPooler` behaves the same
//! at inference): each box is pooled with ROIAlign from the FPN level its size selects
//! (FPN eq. 1, spec §6), and the results are returned in the input box order.

use crate::ops::roi_align::roi_align_levels;
use candle_core::Tensor;

/// The ε the repository's pooler copies add inside the log (machine epsilon of f64).
const LEVEL_EPS: f32 = 2.220446e-16;

#[derive(Debug, Clone)]
pub struct RoiPooler {
    pub output_size: usize,
    /// Spatial scale of each pooled level, finest first (1/4, 1/8, 1/16, 1/32).
    pub scales: Vec<f32>,
    pub sampling_ratio: usize,
    pub aligned: bool,
    pub canonical_box_size: f32,
    pub canonical_level: i32,
    min_level: i32,
    max_level: i32,
}

impl RoiPooler {
    /// `scales` must be consecutive powers of 1/2 (one per FPN level); the usual values are
    /// `canonical_box_size = 224`, `canonical_level = 4`.
    pub fn new(
        output_size: usize,
        scales: &[f32],
        sampling_ratio: usize,
        aligned: bool,
        canonical_box_size: f32,
        canonical_level: i32,
    ) -> candle_core::Result<RoiPooler> {
        if scales.is_empty() || output_size == 0 {
            candle_core::bail!("RoiPooler: need at least one scale and a positive output size");
        }
        let level_of = |s: f32| -(s.log2());
        let min_level = level_of(scales[0]).round() as i32;
        let max_level = level_of(scales[scales.len() - 1]).round() as i32;
        for (k, &s) in scales.iter().enumerate() {
            let l = level_of(s);
            if (l - (min_level + k as i32) as f32).abs() > 1e-3 {
                candle_core::bail!("RoiPooler: scales {scales:?} are not consecutive powers of 1/2");
            }
        }
        Ok(RoiPooler {
            output_size,
            scales: scales.to_vec(),
            sampling_ratio,
            aligned,
            canonical_box_size,
            canonical_level,
            min_level,
            max_level,
        })
    }

    /// The box pooler of the config (7×7 on p2..p5; `ROIAlignV2` = aligned).
    pub fn for_box_head(cfg: &crate::config::BoxHeadConfig) -> candle_core::Result<RoiPooler> {
        Self::new(cfg.pooler_resolution, &FPN_SCALES, cfg.sampling_ratio, cfg.pooler_type == "ROIAlignV2", 224.0, 4)
    }

    /// The mask pooler of the config (14×14 on p2..p5).
    pub fn for_mask_head(cfg: &crate::config::MaskHeadConfig) -> candle_core::Result<RoiPooler> {
        Self::new(cfg.pooler_resolution, &FPN_SCALES, cfg.sampling_ratio, cfg.pooler_type == "ROIAlignV2", 224.0, 4)
    }

    /// Index (0 = finest) of the level each box is pooled from; f32 arithmetic as torch.
    pub fn assign_levels(&self, boxes: &[[f32; 4]]) -> Vec<usize> {
        boxes
            .iter()
            .map(|b| {
                let area = (b[2] - b[0]) * (b[3] - b[1]);
                let size = area.sqrt();
                let l = (self.canonical_level as f32 + (size / self.canonical_box_size + LEVEL_EPS).log2()).floor();
                // NaN (negative area) goes to the finest level, as torch's clamp of NaN then
                // int64 cast would be undefined anyway.
                let l = if l.is_nan() { self.min_level as f32 } else { l };
                let l = l.clamp(self.min_level as f32, self.max_level as f32) as i32;
                (l - self.min_level) as usize
            })
            .collect()
    }

    /// Pools `boxes` (one image, XYXY input pixels) from `features` (one (1, C, H, W) map per
    /// level) into (R, C, P, P), rows in box order. Differentiable w.r.t. the features.
    pub fn forward(&self, features: &[Tensor], boxes: &[[f32; 4]]) -> candle_core::Result<Tensor> {
        self.forward_batched(features, &[boxes])
    }

    /// Several images at once: `box_lists[i]` belongs to image i of the (N, C, H, W) features;
    /// rows are the boxes of image 0, then image 1, ….
    pub fn forward_batched(&self, features: &[Tensor], box_lists: &[&[[f32; 4]]]) -> candle_core::Result<Tensor> {
        if features.len() != self.scales.len() {
            candle_core::bail!("RoiPooler: {} feature maps for {} scales", features.len(), self.scales.len());
        }
        let (_, c, _, _) = features[0].dims4()?;
        let mut rois: Vec<[f32; 5]> = Vec::new();
        let mut all_boxes: Vec<[f32; 4]> = Vec::new();
        for (i, boxes) in box_lists.iter().enumerate() {
            for b in boxes.iter() {
                rois.push([i as f32, b[0], b[1], b[2], b[3]]);
                all_boxes.push(*b);
            }
        }
        let p = self.output_size;
        if rois.is_empty() {
            return Tensor::zeros((0, c, p, p), features[0].dtype(), features[0].device());
        }
        let levels = self.assign_levels(&all_boxes);
        // One op over all levels: rows come out in box order, no per-level cat + permutation.
        roi_align_levels(features, &self.scales, &rois, &levels, p, self.sampling_ratio, self.aligned)
    }

    /// [`Self::forward`], recording `{stage}.pooler_level` and `{stage}.pooled` (stage = "box"
    /// or "mask").
    pub fn forward_traced(
        &self,
        features: &[Tensor],
        boxes: &[[f32; 4]],
        trace: &mut crate::util::trace::Trace,
        stage: &str,
    ) -> candle_core::Result<Tensor> {
        let pooled = self.forward(features, boxes)?;
        if trace.enabled() {
            trace.record(&format!("{stage}.pooler_level"), &self.levels_tensor(boxes)?);
            trace.record(&format!("{stage}.pooled"), &pooled);
        }
        Ok(pooled)
    }

    /// Level indices as an int64 tensor (the `*.pooler_level` trace tensors).
    pub fn levels_tensor(&self, boxes: &[[f32; 4]]) -> candle_core::Result<Tensor> {
        let l: Vec<i64> = self.assign_levels(boxes).into_iter().map(|v| v as i64).collect();
        Tensor::from_vec(l, boxes.len(), &candle_core::Device::Cpu)
    }
}

/// p2..p5.
pub const FPN_SCALES: [f32; 4] = [0.25, 0.125, 0.0625, 0.03125];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_assignment_follows_fpn_eq1() {
        let p = RoiPooler::new(7, &FPN_SCALES, 0, true, 224.0, 4).unwrap();
        let sq = |s: f32| [0.0, 0.0, s, s];
        // 224 → level 4 (index 2); 112 → level 3; 111.9 → level 2; tiny / empty → 2; huge → 5.
        let got = p.assign_levels(&[sq(224.0), sq(112.0), sq(111.9), sq(0.0), sq(2000.0), sq(448.0)]);
        assert_eq!(got, vec![2, 1, 0, 0, 3, 3]);
    }

    #[test]
    fn scales_must_be_powers_of_two() {
        assert!(RoiPooler::new(7, &[0.25, 0.1], 0, true, 224.0, 4).is_err());
    }
}
