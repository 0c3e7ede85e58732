//! The RPN's output for one image: what the ROI heads pool on.

use candle_core::{Device, Result, Tensor};

/// Proposal boxes (XYXY, clipped to the image) with their objectness logits, sorted by logit
/// descending (detectron2 `Instances` with `proposal_boxes`, `objectness_logits`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Proposals {
    pub boxes: Vec<[f32; 4]>,
    pub objectness_logits: Vec<f32>,
}

impl Proposals {
    pub fn len(&self) -> usize {
        self.boxes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.boxes.is_empty()
    }

    /// `(P, 4)` boxes and `(P,)` logits, f32.
    pub fn to_tensors(&self, device: &Device) -> Result<(Tensor, Tensor)> {
        let boxes = crate::modeling::box_regression::boxes_to_tensor(&self.boxes, device)?;
        let logits = Tensor::from_slice(&self.objectness_logits, self.objectness_logits.len(), device)?;
        Ok((boxes, logits))
    }
}
