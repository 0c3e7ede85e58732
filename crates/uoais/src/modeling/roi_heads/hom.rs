//! The hierarchical occlusion model (spec §8): the heads run in PREDICTION_ORDER, each fed R_M
//! fused with the features of the heads before it, plus the MLC box-feature branch F_B.

use super::amodal_mask_head::AmodalMaskHead;
use super::guidance::Guidance;
use super::head_output::HeadOutput;
use super::mlc::MlcFeatureExtractor;
use super::occlusion_head::OcclusionHead;
use super::visible_mask_head::VisibleMaskHead;
use crate::config::{HeadKind, UoaisConfig};
use crate::util::trace::Trace;
use candle_core::{bail, DType, Result, Tensor};
use candle_nn::VarBuilder;

/// Per-detection outputs of the three heads, in detection order.
#[derive(Debug, Clone)]
pub struct HomOutput {
    /// `(D, 1, 28, 28)`.
    pub visible_logits: Tensor,
    /// `(D, 1, 28, 28)`.
    pub amodal_logits: Tensor,
    /// `(D, 2)`, column 1 = occluded. `None` without an occlusion head (OCC_CLS_AT_MASK false).
    pub occlusion_logits: Option<Tensor>,
    /// sigmoid(visible_logits): what gets pasted.
    pub visible_probs: Tensor,
    pub amodal_probs: Tensor,
    /// softmax(occlusion_logits): label = argmax, score = max.
    pub occlusion_probs: Option<Tensor>,
}

impl HomOutput {
    /// The probabilities the post-processing reads.
    pub fn probs(&self) -> crate::structures::MaskProbs<'_> {
        crate::structures::MaskProbs {
            visible: &self.visible_probs,
            amodal: &self.amodal_probs,
            occlusion: self.occlusion_probs.as_ref(),
        }
    }
}

#[derive(Debug, Clone)]
enum AnyHead {
    Visible(VisibleMaskHead),
    Amodal(AmodalMaskHead),
    Occlusion(OcclusionHead),
}

impl AnyHead {
    fn forward(&self, x: &Tensor, f_b: Option<&Tensor>, trace: &mut Trace) -> Result<HeadOutput> {
        match self {
            AnyHead::Visible(h) => h.forward(x, f_b, trace),
            AnyHead::Amodal(h) => h.forward(x, f_b, trace),
            AnyHead::Occlusion(h) => h.forward(x, f_b, trace),
        }
    }
}

fn trace_name(kind: HeadKind) -> &'static str {
    match kind {
        HeadKind::Visible => "mask.visible",
        HeadKind::Amodal => "mask.amodal",
        HeadKind::Occlusion => "mask.occlusion",
    }
}

#[derive(Debug, Clone)]
pub struct HomHead {
    guidance: Guidance,
    /// In prediction order.
    heads: Vec<(HeadKind, AnyHead)>,
    /// The F_B branch; `None` when MULTI_LEVEL_CODING is off.
    pub mlc: Option<MlcFeatureExtractor>,
    mask_size: usize,
}

impl HomHead {
    /// `vb` at `roi_heads`. Loads every weight of `visible_mask_head`, `amodal_mask_head`,
    /// `occ_cls_mask_head` (if OCC_CLS_AT_MASK) and `extraction_mlc_layer*` (if MLC).
    pub fn load(cfg: &UoaisConfig, vb: &VarBuilder) -> Result<HomHead> {
        let order = &cfg.hom.prediction_order;
        for kind in [HeadKind::Visible, HeadKind::Amodal, HeadKind::Occlusion] {
            let n = order.iter().filter(|k| **k == kind).count();
            let wanted = usize::from(kind != HeadKind::Occlusion || cfg.hom.occ_cls_at_mask);
            if n != wanted {
                bail!(
                    "MODEL.PREDICTION_ORDER {order:?} must contain {kind:?} {wanted} time(s) (OCC_CLS_AT_MASK = {})",
                    cfg.hom.occ_cls_at_mask
                );
            }
        }
        let heads = order
            .iter()
            .enumerate()
            .map(|(pos, &kind)| {
                let head = match kind {
                    HeadKind::Visible => AnyHead::Visible(VisibleMaskHead::load(cfg, &vb.pp("visible_mask_head"), pos)?),
                    HeadKind::Amodal => AnyHead::Amodal(AmodalMaskHead::load(cfg, &vb.pp("amodal_mask_head"), pos)?),
                    HeadKind::Occlusion => AnyHead::Occlusion(OcclusionHead::load(cfg, &vb.pp("occ_cls_mask_head"), pos)?),
                };
                Ok((kind, head))
            })
            .collect::<Result<Vec<_>>>()?;
        let channels = cfg.backbone.fpn_out_channels;
        let mlc = if cfg.hom.multi_level_coding {
            let n_in = if cfg.hom.occ_cls_at_box { 2 } else { 1 };
            Some(MlcFeatureExtractor::load_with_in_channels(vb, n_in * channels, channels, cfg.conv)?)
        } else {
            None
        };
        Ok(HomHead { guidance: Guidance::from_config(cfg)?, heads, mlc, mask_size: 2 * cfg.mask_head.pooler_resolution })
    }

    /// F_B `(D, C, 14, 14)` from the box-head conv1 output of each detection's proposal
    /// (recorded as `mask.F_B`); `None` when MLC is off.
    pub fn box_features(&self, g1: &Tensor, trace: &mut Trace) -> Result<Option<Tensor>> {
        let Some(mlc) = &self.mlc else { return Ok(None) };
        let f_b = mlc.forward(g1)?;
        trace.record("mask.F_B", &f_b);
        Ok(Some(f_b))
    }

    /// `mask_pooled`: R_M `(D, C, 14, 14)` pooled on the detection boxes; `f_b`: F_B (required
    /// with MLC, ignored without).
    pub fn forward(&self, mask_pooled: &Tensor, f_b: Option<&Tensor>, trace: &mut Trace) -> Result<HomOutput> {
        let d = mask_pooled.dim(0)?;
        if d == 0 {
            return self.empty_output(mask_pooled);
        }
        if let Some(f) = f_b {
            if f.dim(0)? != d {
                bail!("F_B has {} rows but there are {d} detections", f.dim(0)?);
            }
        }
        let mut features: Vec<Tensor> = Vec::new();
        let (mut visible, mut amodal, mut occlusion) = (None, None, None);
        for (kind, head) in &self.heads {
            let input = self.guidance.head_input(mask_pooled, &features)?;
            trace.record(&format!("{}.input", trace_name(*kind)), &input);
            let out = head.forward(&input, f_b, trace)?;
            features.push(out.features);
            match kind {
                HeadKind::Visible => visible = Some(out.logits),
                HeadKind::Amodal => amodal = Some(out.logits),
                HeadKind::Occlusion => occlusion = Some(out.logits),
            }
        }
        let (Some(visible_logits), Some(amodal_logits)) = (visible, amodal) else {
            bail!("the prediction order has no visible or no amodal head");
        };
        let visible_probs = candle_nn::ops::sigmoid(&visible_logits)?;
        let amodal_probs = candle_nn::ops::sigmoid(&amodal_logits)?;
        trace.record("mask.visible.probs", &visible_probs);
        trace.record("mask.amodal.probs", &amodal_probs);
        let occlusion_probs = match &occlusion {
            Some(l) => {
                let p = candle_nn::ops::softmax_last_dim(l)?;
                trace.record("mask.occlusion.probs", &p);
                Some(p)
            }
            None => None,
        };
        Ok(HomOutput { visible_logits, amodal_logits, occlusion_logits: occlusion, visible_probs, amodal_probs, occlusion_probs })
    }

    /// D = 0: every head's output is an empty tensor of the right trailing shape (spec §14).
    fn empty_output(&self, like: &Tensor) -> Result<HomOutput> {
        let (dev, m) = (like.device(), self.mask_size);
        let mask = Tensor::zeros((0, 1, m, m), DType::F32, dev)?;
        let has_occ = self.heads.iter().any(|(k, _)| *k == HeadKind::Occlusion);
        let occ = if has_occ { Some(Tensor::zeros((0, 2), DType::F32, dev)?) } else { None };
        Ok(HomOutput {
            visible_logits: mask.clone(),
            amodal_logits: mask.clone(),
            occlusion_logits: occ.clone(),
            visible_probs: mask.clone(),
            amodal_probs: mask,
            occlusion_probs: occ,
        })
    }
}
