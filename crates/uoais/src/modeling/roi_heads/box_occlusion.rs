//! ASN's box-level occlusion classifier (`MODEL.OCC_CLS_AT_BOX`, ARCHITECTURE.md §10): a second
//! box head (`roi_heads.occ_cls_box_head.conv1..N`) on the same 7×7 box-pooled features, and a
//! `FastRCNNOutputLayers` with one class (`roi_heads.occ_cls_box_predictor`: 2 logits, column 1
//! = occluded; its 4 deltas exist in the state dict and are unused). Its conv1 output G1_occ
//! joins G1 in the multi-level-coding branch (concat[G1, G1_occ] → F_B).

use super::box_head::MlcFastRcnnConvFcHead;
use super::box_predictor::FastRcnnOutputLayers;
use crate::config::UoaisConfig;
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

#[derive(Debug, Clone)]
pub struct BoxOcclusionHead {
    head: MlcFastRcnnConvFcHead,
    predictor: FastRcnnOutputLayers,
}

/// What the classifier gives for every proposal of a batch.
#[derive(Debug, Clone)]
pub struct BoxOcclusionOutput {
    /// `(R, 2)`, column 1 = occluded.
    pub logits: Tensor,
    /// The head's conv1 output G1_occ `(R, C, P, P)`.
    pub conv1: Tensor,
}

impl BoxOcclusionHead {
    /// `vb` at `roi_heads`; the head has the box head's geometry (`ROI_BOX_HEAD.*`).
    pub fn load(cfg: &UoaisConfig, vb: &VarBuilder) -> Result<BoxOcclusionHead> {
        let bh = &cfg.box_head;
        let head = MlcFastRcnnConvFcHead::load(bh, cfg.backbone.fpn_out_channels, vb.pp("occ_cls_box_head"), cfg.conv)?;
        let in_features = if bh.num_fc > 0 { bh.fc_dim } else { bh.conv_dim * bh.pooler_resolution * bh.pooler_resolution };
        // `FastRCNNOutputLayers(…, num_classes = 1, cls_agnostic_bbox_reg = True)`.
        let predictor = FastRcnnOutputLayers::load(vb.pp("occ_cls_box_predictor"), in_features, 1, true)?;
        Ok(BoxOcclusionHead { head, predictor })
    }

    /// `pooled`: the box-pooled features `(R, C, P, P)` the box head also reads.
    pub fn forward(&self, pooled: &Tensor) -> Result<BoxOcclusionOutput> {
        let (out, conv1) = self.head.forward(pooled)?;
        let (logits, _unused_deltas) = self.predictor.forward(&out)?;
        Ok(BoxOcclusionOutput { logits, conv1 })
    }
}

/// The F_B input with OCC_CLS_AT_BOX: concat[G1, G1_occ] along channels.
pub fn mlc_input(g1: &Tensor, occlusion: Option<&BoxOcclusionOutput>) -> Result<Tensor> {
    match occlusion {
        Some(o) => Tensor::cat(&[g1, &o.conv1], 1),
        None => Ok(g1.clone()),
    }
}
