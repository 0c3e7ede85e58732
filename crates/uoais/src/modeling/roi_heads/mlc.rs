//! Multi-level coding (spec §8.1, §10): the box-feature branch F_B built from the first box-head
//! conv output, and the per-head fusion convs that merge it into each mask head.

use super::head_layers::{load_conv3x3_relu, ConvStack3, Deconv};
use crate::ops::conv::{Conv2d, ConvPolicy};
use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

/// `roi_heads.extraction_mlc_layer0..2`: deconv 2×2/2 (no activation) → conv+ReLU → conv+ReLU,
/// turning G1 `(D, C, 7, 7)` into F_B `(D, C, 14, 14)`.
#[derive(Debug, Clone)]
pub struct MlcFeatureExtractor {
    upsample: Deconv,
    conv1: Conv2d,
    conv2: Conv2d,
}

impl MlcFeatureExtractor {
    /// `vb` at `roi_heads`; `channels` = FPN / box-head conv width.
    pub fn load(vb: &VarBuilder, channels: usize, policy: ConvPolicy) -> Result<MlcFeatureExtractor> {
        Self::load_with_in_channels(vb, channels, channels, policy)
    }

    /// With OCC_CLS_AT_BOX the deconv takes concat[G1, G1_occ], i.e. `2·channels` inputs.
    pub fn load_with_in_channels(vb: &VarBuilder, in_channels: usize, channels: usize, policy: ConvPolicy) -> Result<MlcFeatureExtractor> {
        Ok(MlcFeatureExtractor {
            upsample: Deconv::load(vb, "extraction_mlc_layer0", in_channels, channels)?,
            conv1: load_conv3x3_relu(vb, "extraction_mlc_layer1", channels, channels, policy)?,
            conv2: load_conv3x3_relu(vb, "extraction_mlc_layer2", channels, channels, policy)?,
        })
    }

    /// F_B from the box-head conv1 output of the detections' proposals.
    pub fn forward(&self, g1: &Tensor) -> Result<Tensor> {
        self.conv2.forward(&self.conv1.forward(&self.upsample.forward(g1)?)?)
    }
}

/// A head's `<prefix>0..2` convs: concat[fcn1 output, F_B] (2C) → 2C → 2C → C, each +ReLU.
/// The weights exist whether or not MLC is on (the reference always builds them).
#[derive(Debug, Clone)]
pub struct MlcFusion {
    convs: ConvStack3,
}

impl MlcFusion {
    pub fn load(vb: &VarBuilder, prefix: &str, conv_dim: usize, policy: ConvPolicy) -> Result<MlcFusion> {
        let c2 = 2 * conv_dim;
        Ok(MlcFusion { convs: ConvStack3::load(vb, prefix, [c2, c2, c2, conv_dim], policy)? })
    }

    pub fn forward(&self, fcn1_out: &Tensor, f_b: &Tensor) -> Result<Tensor> {
        self.convs.forward(&Tensor::cat(&[fcn1_out, f_b], 1)?)
    }
}
