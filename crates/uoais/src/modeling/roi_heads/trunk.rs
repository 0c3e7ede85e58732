//! The trunk every HOM head shares (spec §8.4–8.6): its guidance convs, then the `NUM_CONV`
//! mask convs with the MLC fusion (concat F_B → 3 convs) right after the first one.

use super::guidance::Guidance;
use super::head_layers::{load_conv, ConvStack3};
use crate::ops::conv::{Conv2d, ConvDims};
use super::mlc::MlcFusion;
use crate::config::{HeadKind, UoaisConfig};
use crate::util::trace::Trace;
use candle_core::{bail, Module, Result, Tensor};
use candle_nn::VarBuilder;

/// Where a head's trunk weights live and what its trace entries are called.
#[derive(Debug, Clone, Copy)]
pub struct TrunkNames {
    pub kind: HeadKind,
    /// e.g. `visible_guidance_layer` (+ 0..2).
    pub guidance: &'static str,
    /// e.g. `visible_mask_fcn` (+ 1..N).
    pub fcn: &'static str,
    /// e.g. `visible_mlc_layer` (+ 0..2).
    pub mlc: &'static str,
    /// e.g. `mask.visible` → `mask.visible.fcn1_out`.
    pub trace: &'static str,
}

#[derive(Debug, Clone)]
pub struct Trunk {
    names: TrunkNames,
    guidance: Option<ConvStack3>,
    fcn: Vec<Conv2d>,
    mlc: MlcFusion,
    use_mlc: bool,
}

impl Trunk {
    /// `fcn_stride(k)`: stride of mask conv k (0-based); the occlusion head's second conv has 2.
    pub fn load(
        cfg: &UoaisConfig,
        vb: &VarBuilder,
        names: TrunkNames,
        position: usize,
        fcn_stride: impl Fn(usize) -> usize,
    ) -> Result<Trunk> {
        let conv_dim = cfg.mask_head.conv_dim;
        let in_channels = cfg.backbone.fpn_out_channels;
        let num_conv = cfg.mask_head.num_conv;
        if num_conv == 0 {
            bail!("ROI_MASK_HEAD.NUM_CONV 0 is not supported (MLC fuses after the first conv)");
        }
        let guidance = Guidance::from_config(cfg)?.load_convs(vb, names.guidance, names.kind, position, conv_dim, cfg.conv)?;
        let fcn = (0..num_conv)
            .map(|k| {
                let cin = if k == 0 { in_channels } else { conv_dim };
                load_conv(vb, &format!("{}{}", names.fcn, k + 1), ConvDims::new(cin, conv_dim, 3), fcn_stride(k), true, cfg.conv)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Trunk {
            names,
            guidance,
            fcn,
            mlc: MlcFusion::load(vb, names.mlc, conv_dim, cfg.conv)?,
            use_mlc: cfg.hom.multi_level_coding,
        })
    }

    /// Records `<trace>.guidance_out`, `.fcn1_out`, `.mlc_out` on the way.
    pub fn forward(&self, x: &Tensor, f_b: Option<&Tensor>, trace: &mut Trace) -> Result<Tensor> {
        let t = self.names.trace;
        let mut x = x.clone();
        if let Some(g) = &self.guidance {
            x = g.forward(&x)?;
            trace.record(&format!("{t}.guidance_out"), &x);
        }
        for (i, conv) in self.fcn.iter().enumerate() {
            x = conv.forward(&x)?;
            if i == 0 {
                trace.record(&format!("{t}.fcn1_out"), &x);
                if self.use_mlc {
                    let Some(f_b) = f_b else { bail!("{t}: MULTI_LEVEL_CODING is on but no F_B was given") };
                    x = self.mlc.forward(&x, f_b)?;
                    trace.record(&format!("{t}.mlc_out"), &x);
                }
            }
        }
        Ok(x)
    }
}
