//! `FastRCNNOutputLayers` (spec §7.2): two linear layers on the flattened box-head features,
//! class logits (K+1 columns, background last) and box deltas (4 per regressed class).

use candle_core::{Module, Tensor};
use candle_nn::{Linear, VarBuilder};

#[derive(Debug, Clone)]
pub struct FastRcnnOutputLayers {
    cls_score: Linear,
    bbox_pred: Linear,
    pub num_classes: usize,
    pub cls_agnostic: bool,
}

impl FastRcnnOutputLayers {
    /// `vb` at `roi_heads.box_predictor`; `in_features` = C·P·P of the flattened head output.
    pub fn load(vb: VarBuilder, in_features: usize, num_classes: usize, cls_agnostic: bool) -> candle_core::Result<Self> {
        let reg_classes = if cls_agnostic { 1 } else { num_classes };
        let layer = |name: &str, out: usize| -> candle_core::Result<Linear> {
            let v = vb.pp(name);
            let w = v.get((out, in_features), "weight")?;
            let b = v.get(out, "bias")?;
            Ok(Linear::new(w, Some(b)))
        };
        Ok(FastRcnnOutputLayers {
            cls_score: layer("cls_score", num_classes + 1)?,
            bbox_pred: layer("bbox_pred", 4 * reg_classes)?,
            num_classes,
            cls_agnostic,
        })
    }

    /// `x`: (R, C, P, P) or (R, D). Returns ((R, K+1) logits, (R, 4·reg_classes) deltas).
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        let x = if x.rank() > 2 { x.flatten_from(1)? } else { x.clone() };
        Ok((self.cls_score.forward(&x)?, self.bbox_pred.forward(&x)?))
    }
}
