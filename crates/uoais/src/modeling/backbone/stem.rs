//! detectron2 `BasicStem`: conv 7×7/2 (FrozenBN folded) → ReLU → max-pool 3×3/2 pad 1.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use super::bottleneck::{BodyConv, NormMode, NormObserver};
use crate::ops::conv::{Conv2d, ConvPolicy};
use crate::ops::max_pool::max_pool_3x3_s2;

#[derive(Debug, Clone)]
pub struct Stem {
    conv: Conv2d,
    path: String,
}

impl Stem {
    /// `vb` is scoped at the stem; `conv_name` is `conv1` (detectron2) or `conv_1` (the depth
    /// branch of the RGB-D model).
    pub fn load(vb: VarBuilder, conv_name: &'static str, in_channels: usize, out_channels: usize, policy: ConvPolicy, norm: NormMode) -> Result<Self> {
        let conv = stem_conv(conv_name, in_channels, out_channels);
        Ok(Stem { conv: conv.load(&vb, policy, norm)?, path: conv.path(&vb) })
    }

    /// The stem of a [`NormMode::Observed`] body.
    pub fn forward_observed(&self, x: &Tensor, obs: &mut dyn NormObserver) -> Result<Tensor> {
        max_pool_3x3_s2(&obs.normalise(&self.path, self.conv.forward(x)?)?.relu()?)
    }

    pub fn out_channels(&self) -> usize {
        self.conv.out_channels()
    }
}

impl Module for Stem {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        max_pool_3x3_s2(&self.conv.forward_relu(x)?)
    }
}

/// The stem's 7×7 stride-2 conv (module `conv_name`, FrozenBN `conv_name.norm`).
pub fn stem_conv(conv_name: &'static str, in_channels: usize, out_channels: usize) -> BodyConv {
    BodyConv { name: conv_name, in_channels, out_channels, kernel: 7, stride: 2, padding: 3, dilation: 1 }
}
