//! `roi_heads.amodal_mask_head` (`AmodalMaskRCNNConvUpsampleHead`, spec §8.5).

use super::head_output::HeadOutput;
use super::mask_head::MaskConvUpsampleHead;
use super::trunk::TrunkNames;
use crate::config::{HeadKind, UoaisConfig};
use crate::util::trace::Trace;
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

const NAMES: TrunkNames = TrunkNames {
    kind: HeadKind::Amodal,
    guidance: "amodal_guidance_layer",
    fcn: "amodal_mask_fcn",
    mlc: "amodal_mlc_layer",
    trace: "mask.amodal",
};

#[derive(Debug, Clone)]
pub struct AmodalMaskHead(MaskConvUpsampleHead);

impl AmodalMaskHead {
    /// `vb` at `roi_heads.amodal_mask_head`.
    pub fn load(cfg: &UoaisConfig, vb: &VarBuilder, position_in_order: usize) -> Result<Self> {
        Ok(AmodalMaskHead(MaskConvUpsampleHead::load(cfg, vb, NAMES, position_in_order)?))
    }

    /// `x`: the guided input `(D, n·C, 14, 14)`; returns amodal logits and F_A.
    pub fn forward(&self, x: &Tensor, f_b: Option<&Tensor>, trace: &mut Trace) -> Result<HeadOutput> {
        self.0.forward(x, f_b, trace)
    }
}
