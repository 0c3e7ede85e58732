//! [`Conv2d`]: the one convolution layer of the model, with detectron2's parameter names
//! (`<module>.weight`, optional `<module>.bias`, optional FrozenBN `<module>.norm` folded in).

use super::{conv2d, conv2d_residual_relu, residual_relu, ConvPolicy, ConvSpec};
use crate::ops::frozen_bn::FrozenBatchNorm;
use candle_core::{DType, Module, Result, Tensor};
use candle_nn::VarBuilder;

/// Input channels, output channels and the (square) kernel size of a convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvDims {
    pub in_channels: usize,
    pub out_channels: usize,
    pub kernel: usize,
}

impl ConvDims {
    pub fn new(in_channels: usize, out_channels: usize, kernel: usize) -> Self {
        ConvDims { in_channels, out_channels, kernel }
    }
}

/// A convolution with optional bias and ReLU, lowered as its [`ConvPolicy`] says.
#[derive(Debug, Clone)]
pub struct Conv2d {
    weight: Tensor,
    bias: Option<Tensor>,
    spec: ConvSpec,
    relu: bool,
    policy: ConvPolicy,
}

impl Conv2d {
    pub fn new(weight: Tensor, bias: Option<Tensor>, spec: ConvSpec, policy: ConvPolicy) -> Self {
        Conv2d { weight, bias, spec, relu: false, policy }
    }

    /// Reads `weight` (out, in/groups, k, k) and, if `bias`, `bias` (out) with exactly these
    /// shapes.
    pub fn load(vb: &VarBuilder, shape: ConvDims, spec: ConvSpec, bias: bool, policy: ConvPolicy) -> Result<Self> {
        let ConvDims { in_channels, out_channels, kernel } = shape;
        let weight = vb.get((out_channels, in_channels / spec.groups.max(1), kernel, kernel), "weight")?;
        let bias = if bias { Some(vb.get(out_channels, "bias")?) } else { None };
        Ok(Conv2d::new(weight, bias, spec, policy))
    }

    /// A bias-free conv followed by detectron2's `FrozenBatchNorm2d` (module `<vb>.norm`),
    /// with the normalisation folded into the conv's weight and bias.
    pub fn load_with_frozen_bn(vb: &VarBuilder, shape: ConvDims, spec: ConvSpec, policy: ConvPolicy) -> Result<Self> {
        let conv = Conv2d::load(vb, shape, spec, false, policy)?;
        let bn = FrozenBatchNorm::load(vb.pp("norm"), shape.out_channels)?;
        conv.fold(&bn)
    }

    /// The layer followed by a ReLU (applied in the same pass over the output).
    pub fn with_relu(self) -> Self {
        Conv2d { relu: true, ..self }
    }

    /// The conv followed by `bn`, as one conv: W' = W·scale\[o\], b' = b·scale + shift.
    pub fn fold(self, bn: &FrozenBatchNorm) -> Result<Self> {
        let o = self.weight.dim(0)?;
        if bn.channels() != o {
            candle_core::bail!("cannot fold a FrozenBN of {} channels into a conv of {o} outputs", bn.channels());
        }
        let scale = bn.scale().to_dtype(self.weight.dtype())?;
        let weight = self.weight.broadcast_mul(&scale.reshape((o, 1, 1, 1))?)?;
        let shift = bn.shift().to_dtype(self.weight.dtype())?;
        let bias = match &self.bias {
            None => shift,
            Some(b) => (b * &scale)?.add(&shift)?,
        };
        Ok(Conv2d { weight, bias: Some(bias), ..self })
    }

    pub fn weight(&self) -> &Tensor {
        &self.weight
    }

    pub fn bias(&self) -> Option<&Tensor> {
        self.bias.as_ref()
    }

    pub fn spec(&self) -> ConvSpec {
        self.spec
    }

    pub fn out_channels(&self) -> usize {
        self.weight.dims()[0]
    }

    pub fn dtype(&self) -> DType {
        self.weight.dtype()
    }

    /// `relu(conv(x))` in one pass over the output, whether or not the layer has its ReLU.
    pub fn forward_relu(&self, x: &Tensor) -> Result<Tensor> {
        conv2d(self.policy, x, &self.weight, self.bias.as_ref(), self.spec, true)
    }

    /// `relu(self.forward(x) + residual)`, the residual added in the conv's own pass over the
    /// output where the kernel allows (a bottleneck's last conv and its shortcut).
    pub fn forward_residual_relu(&self, x: &Tensor, residual: &Tensor) -> Result<Tensor> {
        if self.relu {
            return residual_relu(self.forward(x)?, residual);
        }
        conv2d_residual_relu(self.policy, x, &self.weight, self.bias.as_ref(), self.spec, residual)
    }
}

impl Module for Conv2d {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        conv2d(self.policy, x, &self.weight, self.bias.as_ref(), self.spec, self.relu)
    }
}
