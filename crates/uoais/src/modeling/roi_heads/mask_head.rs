//! The conv-upsample mask head the visible and amodal heads share (spec §8.4, §8.5):
//! trunk → F; logits = predictor(ReLU(deconv(F))).

use super::head_layers::{load_conv, Deconv};
use crate::ops::conv::{Conv2d, ConvDims};
use super::head_output::HeadOutput;
use super::trunk::{Trunk, TrunkNames};
use crate::config::UoaisConfig;
use crate::util::trace::Trace;
use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

#[derive(Debug, Clone)]
pub struct MaskConvUpsampleHead {
    trace: &'static str,
    trunk: Trunk,
    deconv: Deconv,
    predictor: Conv2d,
}

impl MaskConvUpsampleHead {
    /// `vb` at the head module (e.g. `roi_heads.visible_mask_head`); `position` = index of the head
    /// in PREDICTION_ORDER.
    pub fn load(cfg: &UoaisConfig, vb: &VarBuilder, names: TrunkNames, position: usize) -> Result<Self> {
        let conv_dim = cfg.mask_head.conv_dim;
        Ok(MaskConvUpsampleHead {
            trace: names.trace,
            trunk: Trunk::load(cfg, vb, names, position, |_| 1)?,
            deconv: Deconv::load(vb, "deconv", conv_dim, conv_dim)?,
            // NUM_CLASSES = 1: one mask channel whatever CLS_AGNOSTIC_MASK says.
            predictor: load_conv(vb, "predictor", ConvDims::new(conv_dim, 1, 1), 1, false, cfg.conv)?,
        })
    }

    pub fn forward(&self, x: &Tensor, f_b: Option<&Tensor>, trace: &mut Trace) -> Result<HeadOutput> {
        let features = self.trunk.forward(x, f_b, trace)?;
        trace.record(&format!("{}.features", self.trace), &features);
        let logits = self.predictor.forward(&self.deconv.forward_relu(&features)?)?;
        trace.record(&format!("{}.logits", self.trace), &logits);
        Ok(HeadOutput { logits, features })
    }
}
