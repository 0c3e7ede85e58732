//! `roi_heads.occ_cls_mask_head` (`OCCCLSMaskHead`, spec §8.6): occlusion classification on the
//! 14×14 mask-level features. fcn2 has stride 2 (14 → 7); a linear layer on the flattened 7×7 map
//! gives the 2 logits (column 1 = occluded); deconv(F_O) without activation is the feature handed
//! to later heads (unused when O is last, but loaded so every checkpoint key is consumed).

use super::head_layers::Deconv;
use super::head_output::HeadOutput;
use super::trunk::{Trunk, TrunkNames};
use crate::config::{HeadKind, UoaisConfig};
use crate::util::trace::Trace;
use candle_core::{Result, Tensor};
use candle_nn::{Linear, Module, VarBuilder};

const TRACE: &str = NAMES.trace;

const NAMES: TrunkNames = TrunkNames {
    kind: HeadKind::Occlusion,
    guidance: "occlusion_guidance_layer",
    fcn: "_occ_cls_fcn",
    mlc: "occ_cls__mlc_layer",
    trace: "mask.occlusion",
};

#[derive(Debug, Clone)]
pub struct OcclusionHead {
    trunk: Trunk,
    predictor: Linear,
    deconv: Deconv,
}

impl OcclusionHead {
    /// `vb` at `roi_heads.occ_cls_mask_head`.
    pub fn load(cfg: &UoaisConfig, vb: &VarBuilder, position_in_order: usize) -> Result<Self> {
        let conv_dim = cfg.mask_head.conv_dim;
        // The reference sizes the linear layer from the pooled shape: C · (P/2 or 1)².
        let half = (cfg.mask_head.pooler_resolution / 2).max(1);
        let fc_in = cfg.backbone.fpn_out_channels * half * half;
        Ok(OcclusionHead {
            trunk: Trunk::load(cfg, vb, NAMES, position_in_order, |k| if k == 1 { 2 } else { 1 })?,
            // The reference's init loop ends with c2_msra_fill on the linear layer too.
            predictor: Linear::new(
                vb.pp("predictor").get((2, fc_in), "weight")?,
                Some(vb.pp("predictor").get(2, "bias")?),
            ),
            deconv: Deconv::load(vb, "deconv", conv_dim, conv_dim)?,
        })
    }

    /// `x`: the guided input `(D, n·C, 14, 14)`; returns the occlusion logits `(D, 2)` and deconv(F_O).
    pub fn forward(&self, x: &Tensor, f_b: Option<&Tensor>, trace: &mut Trace) -> Result<HeadOutput> {
        let x = self.trunk.forward(x, f_b, trace)?;
        trace.record(&format!("{TRACE}.pre_fc"), &x);
        let logits = self.predictor.forward(&x.flatten_from(1)?)?;
        trace.record(&format!("{TRACE}.logits"), &logits);
        let features = self.deconv.forward(&x)?;
        trace.record(&format!("{TRACE}.deconv_out"), &features);
        Ok(HeadOutput { logits, features })
    }
}
