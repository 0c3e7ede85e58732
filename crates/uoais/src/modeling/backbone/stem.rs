//! detectron2 `BasicStem`: conv 7×7/2 (FrozenBN folded) → ReLU → max-pool 3×3/2 pad 1.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use super::bottleneck::{BodyConv, NormMode, NormObserver};
use crate::ops::conv::{out_size, Conv2d, ConvPolicy, Windows};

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

/// `F.max_pool2d(x, kernel_size=3, stride=2, padding=1)` with −∞ padding, as the maximum of
/// nine strided views: only `maximum` and view ops, all of which candle can backpropagate
/// (its `max_pool2d` has no backward when kernel ≠ stride, and the depth stem is trained).
pub fn max_pool_3x3_s2(x: &Tensor) -> Result<Tensor> {
    let (_, _, h, w) = x.dims4()?;
    let out = (out_size(h, 3, 2, 1, 1)?, out_size(w, 3, 2, 1, 1)?);
    let win = Windows::new(x, (1, 1), (2, 2), 2, out, f64::NEG_INFINITY)?;
    let mut acc = win.tap(0, 0)?.contiguous()?;
    for dy in 0..3 {
        for dx in 0..3 {
            if (dy, dx) != (0, 0) {
                acc = acc.maximum(&win.tap(dy, dx)?)?;
            }
        }
    }
    Ok(acc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn max_pool_matches_a_direct_loop() -> Result<()> {
        let (h, w) = (7, 10);
        let x = Tensor::randn(0f32, 1., (1, 2, h, w), &Device::Cpu)?;
        let y = max_pool_3x3_s2(&x)?;
        let (oh, ow) = ((h - 1) / 2 + 1, (w - 1) / 2 + 1);
        assert_eq!(y.dims(), &[1, 2, oh, ow]);
        let xv = x.flatten_all()?.to_vec1::<f32>()?;
        let yv = y.flatten_all()?.to_vec1::<f32>()?;
        for c in 0..2 {
            for i in 0..oh {
                for j in 0..ow {
                    let mut m = f32::NEG_INFINITY;
                    for yy in (2 * i).saturating_sub(1)..(2 * i + 2).min(h) {
                        for xx in (2 * j).saturating_sub(1)..(2 * j + 2).min(w) {
                            m = m.max(xv[(c * h + yy) * w + xx]);
                        }
                    }
                    assert_eq!(yv[(c * oh + i) * ow + j], m);
                }
            }
        }
        Ok(())
    }
}
