//! Layers the ROI mask heads are built from, loaded under their PyTorch names
//! (`<module>.weight`, `<module>.bias`): convolution + bias (+ ReLU) and the 2×2 transposed conv.
//! Fresh weights for training from scratch come from `train::init`, by name.

use crate::ops::conv::{Conv2d, ConvDims, ConvPolicy, ConvSpec};
use crate::ops::conv_transpose::{conv_transpose2x2, conv_transpose2x2_act};
use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

/// detectron2 `Conv2d` with bias and optional ReLU, loaded from `name.weight`
/// `[cout, cin, k, k]` and `name.bias` `[cout]`; square kernel, padding (k−1)/2.
pub fn load_conv(vb: &VarBuilder, name: &str, dims: ConvDims, stride: usize, relu: bool, policy: ConvPolicy) -> Result<Conv2d> {
    let spec = ConvSpec::new(stride, (dims.kernel - 1) / 2);
    let conv = Conv2d::load(&vb.pp(name), dims, spec, true, policy)?;
    Ok(if relu { conv.with_relu() } else { conv })
}

/// A 3×3 conv, stride 1, followed by ReLU: what nearly every head layer is.
pub fn load_conv3x3_relu(vb: &VarBuilder, name: &str, cin: usize, cout: usize, policy: ConvPolicy) -> Result<Conv2d> {
    load_conv(vb, name, ConvDims::new(cin, cout, 3), 1, true, policy)
}

/// `ConvTranspose2d(cin, cout, kernel 2, stride 2, padding 0)` with bias.
#[derive(Debug, Clone)]
pub struct Deconv {
    weight: Tensor,
    bias: Tensor,
}

impl Deconv {
    /// Loads `name.weight` `[cin, cout, 2, 2]` and `name.bias` `[cout]`.
    pub fn load(vb: &VarBuilder, name: &str, cin: usize, cout: usize) -> Result<Deconv> {
        let vb = vb.pp(name);
        Ok(Deconv {
            weight: vb.get((cin, cout, 2, 2), "weight")?,
            bias: vb.get(cout, "bias")?,
        })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        conv_transpose2x2(x, &self.weight, Some(&self.bias))
    }

    /// `relu(self.forward(x))`, in one pass at inference.
    pub fn forward_relu(&self, x: &Tensor) -> Result<Tensor> {
        conv_transpose2x2_act(x, &self.weight, Some(&self.bias), true)
    }
}

/// Three 3×3+ReLU convs `a→b`, `b→c`, `c→d` named `<prefix>0..2` (the guidance and MLC stacks).
#[derive(Debug, Clone)]
pub struct ConvStack3 {
    layers: [Conv2d; 3],
}

impl ConvStack3 {
    pub fn load(vb: &VarBuilder, prefix: &str, widths: [usize; 4], policy: ConvPolicy) -> Result<ConvStack3> {
        let layer = |i: usize| load_conv3x3_relu(vb, &format!("{prefix}{i}"), widths[i], widths[i + 1], policy);
        Ok(ConvStack3 { layers: [layer(0)?, layer(1)?, layer(2)?] })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.layers.iter().try_fold(x.clone(), |x, l| l.forward(&x))
    }
}
