//! What each head of the hierarchical occlusion model returns.

use candle_core::Tensor;

/// One head's prediction and the feature map it hands to the heads after it (spec §8.3).
#[derive(Debug, Clone)]
pub struct HeadOutput {
    /// Visible / amodal: mask logits `(D, 1, 28, 28)`; occlusion: class logits `(D, 2)`.
    pub logits: Tensor,
    /// Visible / amodal: the trunk output F_V / F_A `(D, C, 14, 14)` (before the deconv);
    /// occlusion: deconv(F_O) `(D, C, 14, 14)`, no activation.
    pub features: Tensor,
}
