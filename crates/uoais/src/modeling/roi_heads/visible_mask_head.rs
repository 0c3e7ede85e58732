//! `roi_heads.visible_mask_head` (`VisibleMaskRCNNConvUpsampleHead`, spec §8.4).

use super::head_output::HeadOutput;
use super::mask_head::MaskConvUpsampleHead;
use super::trunk::TrunkNames;
use crate::config::{HeadKind, UoaisConfig};
use crate::util::trace::Trace;
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

const NAMES: TrunkNames = TrunkNames {
    kind: HeadKind::Visible,
    guidance: "visible_guidance_layer",
    fcn: "visible_mask_fcn",
    mlc: "visible_mlc_layer",
    trace: "mask.visible",
};

#[derive(Debug, Clone)]
pub struct VisibleMaskHead(MaskConvUpsampleHead);

impl VisibleMaskHead {
    /// `vb` at `roi_heads.visible_mask_head`.
    pub fn load(cfg: &UoaisConfig, vb: &VarBuilder, position_in_order: usize) -> Result<Self> {
        Ok(VisibleMaskHead(MaskConvUpsampleHead::load(cfg, vb, NAMES, position_in_order)?))
    }

    /// `x`: the guided input `(D, n·C, 14, 14)`; returns visible logits and F_V.
    pub fn forward(&self, x: &Tensor, f_b: Option<&Tensor>, trace: &mut Trace) -> Result<HeadOutput> {
        self.0.forward(x, f_b, trace)
    }
}
