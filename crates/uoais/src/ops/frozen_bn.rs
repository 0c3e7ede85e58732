//! detectron2's `FrozenBatchNorm2d`: a per-channel affine map from four stored buffers.
//!
//! The buffers never change, so the layer is reduced at load time to `y = x·scale + shift`,
//! computed in f32 exactly as detectron2's forward does
//! (`scale = weight * (running_var + eps).rsqrt()`, `shift = bias - running_mean * scale`),
//! and is normally folded into the preceding conv (`Conv2d::fold`).

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

/// detectron2's FrozenBatchNorm2d epsilon.
pub const EPS: f64 = 1e-5;

#[derive(Debug, Clone)]
pub struct FrozenBatchNorm {
    scale: Tensor,
    shift: Tensor,
}

impl FrozenBatchNorm {
    /// Reads `weight`, `bias`, `running_mean`, `running_var` (each of `channels` elements).
    pub fn load(vb: VarBuilder, channels: usize) -> Result<Self> {
        Self::load_with_eps(vb, channels, EPS)
    }

    /// [`load`](Self::load) with another epsilon (an eval-mode `BatchNorm2d`, e.g. CG-Net's).
    pub fn load_with_eps(vb: VarBuilder, channels: usize, eps: f64) -> Result<Self> {
        let weight = vb.get(channels, "weight")?;
        let bias = vb.get(channels, "bias")?;
        let mean = vb.get(channels, "running_mean")?;
        let var = vb.get(channels, "running_var")?;
        Self::from_buffers_eps(&weight, &bias, &mean, &var, eps)
    }

    pub fn from_buffers(weight: &Tensor, bias: &Tensor, running_mean: &Tensor, running_var: &Tensor) -> Result<Self> {
        Self::from_buffers_eps(weight, bias, running_mean, running_var, EPS)
    }

    fn from_buffers_eps(weight: &Tensor, bias: &Tensor, running_mean: &Tensor, running_var: &Tensor, eps: f64) -> Result<Self> {
        let scale = weight.mul(&(running_var + eps)?.sqrt()?.recip()?)?;
        let shift = bias.sub(&running_mean.mul(&scale)?)?;
        Ok(FrozenBatchNorm { scale, shift })
    }

    pub fn channels(&self) -> usize {
        self.scale.elem_count()
    }

    pub fn scale(&self) -> &Tensor {
        &self.scale
    }

    pub fn shift(&self) -> &Tensor {
        &self.shift
    }

    /// The unfolded layer on (N,C,H,W): `x·scale + shift` per channel.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let c = self.channels();
        x.broadcast_mul(&self.scale.reshape((1, c, 1, 1))?)?.broadcast_add(&self.shift.reshape((1, c, 1, 1))?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::conv::{Conv2d, ConvPolicy, ConvSpec};
    use candle_core::{Device, Module};

    #[test]
    fn folded_conv_equals_conv_then_bn() -> Result<()> {
        let dev = Device::Cpu;
        let x = Tensor::randn(0f32, 1., (1, 4, 6, 7), &dev)?;
        let w = Tensor::randn(0f32, 1., (5, 4, 3, 3), &dev)?;
        let gamma = Tensor::randn(1f32, 0.3, 5, &dev)?;
        let beta = Tensor::randn(0f32, 1., 5, &dev)?;
        let mean = Tensor::randn(0f32, 1., 5, &dev)?;
        let var = Tensor::rand(0.5f32, 2., 5, &dev)?;
        let bn = FrozenBatchNorm::from_buffers(&gamma, &beta, &mean, &var)?;
        let conv = Conv2d::new(w, None, ConvSpec::new(1, 1), ConvPolicy::default());
        let unfolded = bn.forward(&conv.forward(&x)?)?;
        // The reference formula, spelled out.
        let c = |t: &Tensor| t.reshape((1, 5, 1, 1));
        let direct = conv
            .forward(&x)?
            .broadcast_sub(&c(&mean)?)?
            .broadcast_div(&c(&(&var + EPS)?.sqrt()?)?)?
            .broadcast_mul(&c(&gamma)?)?
            .broadcast_add(&c(&beta)?)?;
        let folded = conv.fold(&bn)?.forward(&x)?;
        for other in [&direct, &folded] {
            let d = (&unfolded - other)?.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>()?;
            assert!(d < 1e-4, "max diff {d}");
        }
        Ok(())
    }
}
