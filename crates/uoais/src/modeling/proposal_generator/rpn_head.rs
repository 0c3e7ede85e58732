//! detectron2 `StandardRPNHead` (spec §5.2): one shared 3×3 conv + ReLU, then two sibling 1×1
//! convs predicting per-anchor objectness logits and box deltas, applied to every level.

use crate::ops::conv::{Conv2d, ConvDims, ConvPolicy, ConvSpec};
use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

#[derive(Debug, Clone)]
pub struct StandardRpnHead {
    conv: Conv2d,
    objectness_logits: Conv2d,
    anchor_deltas: Conv2d,
    num_anchors: usize,
    box_dim: usize,
}

impl StandardRpnHead {
    /// `vb` at `proposal_generator.rpn_head`.
    pub fn load(vb: VarBuilder, in_channels: usize, num_anchors: usize, box_dim: usize, policy: ConvPolicy) -> Result<Self> {
        let conv = |name: &str, out: usize, k: usize| Conv2d::load(&vb.pp(name), ConvDims::new(in_channels, out, k), ConvSpec::same(k), true, policy);
        Ok(StandardRpnHead {
            conv: conv("conv", in_channels, 3)?.with_relu(),
            objectness_logits: conv("objectness_logits", num_anchors, 1)?,
            anchor_deltas: conv("anchor_deltas", num_anchors * box_dim, 1)?,
            num_anchors,
            box_dim,
        })
    }

    pub fn num_anchors(&self) -> usize {
        self.num_anchors
    }

    pub fn box_dim(&self) -> usize {
        self.box_dim
    }

    /// Per level: objectness logits `(N, A, H, W)` and deltas `(N, A·box_dim, H, W)`, the raw
    /// conv outputs (flatten them with `layout::flatten_*`).
    pub fn forward(&self, features: &[Tensor]) -> Result<(Vec<Tensor>, Vec<Tensor>)> {
        let mut logits = Vec::with_capacity(features.len());
        let mut deltas = Vec::with_capacity(features.len());
        for x in features {
            let t = self.conv.forward(x)?;
            logits.push(self.objectness_logits.forward(&t)?);
            deltas.push(self.anchor_deltas.forward(&t)?);
        }
        Ok((logits, deltas))
    }
}
