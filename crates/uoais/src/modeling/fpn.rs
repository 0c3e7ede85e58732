//! detectron2 `FPN` (spec ARCHITECTURE.md §4): lateral 1×1 convs, top-down nearest 2× upsampling
//! with "sum" fusion, 3×3 output convs, and P6 = P5[.., ::2, ::2] (`LastLevelMaxPool`).

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use crate::config::UoaisConfig;
use crate::ops::conv::{subsample, Conv2d, ConvDims, ConvSpec, TrainingSums};
use crate::util::trace::Trace;

/// p2..p6.
#[derive(Debug, Clone)]
pub struct FpnOutput {
    pub levels: Vec<Tensor>,
}

impl FpnOutput {
    /// Strides of p2..p6 in input pixels.
    pub const STRIDES: [usize; 5] = [4, 8, 16, 32, 64];

    /// Level `pk` for k = 2..=6.
    pub fn p(&self, k: usize) -> Result<&Tensor> {
        k.checked_sub(2)
            .and_then(|i| self.levels.get(i))
            .ok_or_else(|| candle_core::Error::Msg(format!("FPN has no level p{k} (p2..p{})", self.levels.len() + 1)))
    }
}

#[derive(Debug, Clone)]
pub struct Fpn {
    /// Index i ↔ level i+2.
    lateral: Vec<Conv2d>,
    output: Vec<Conv2d>,
}

impl Fpn {
    /// `vb` scoped at `backbone`; `in_channels` = channels of res2..res5.
    pub fn load(cfg: &UoaisConfig, vb: VarBuilder, in_channels: &[usize]) -> Result<Self> {
        let out = cfg.backbone.fpn_out_channels;
        let mut lateral = Vec::with_capacity(in_channels.len());
        let mut output = Vec::with_capacity(in_channels.len());
        let spec = |padding| ConvSpec::new(1, padding).with_training_sums(TrainingSums::F64);
        for (i, &c) in in_channels.iter().enumerate() {
            let k = i + 2;
            lateral.push(Conv2d::load(&vb.pp(format!("fpn_lateral{k}")), ConvDims::new(c, out, 1), spec(0), true, cfg.conv)?);
            output.push(Conv2d::load(&vb.pp(format!("fpn_output{k}")), ConvDims::new(out, out, 3), spec(1), true, cfg.conv)?);
        }
        Ok(Fpn { lateral, output })
    }

    /// p2..p6 from res2..res5, recording `fpn.p2`..`fpn.p6`.
    pub fn forward(&self, feats: &[Tensor], trace: &mut Trace) -> Result<FpnOutput> {
        let n = self.lateral.len();
        if feats.len() != n || n == 0 {
            candle_core::bail!("FPN built for {n} input levels, got {}", feats.len());
        }
        let mut levels = vec![None; n];
        let mut prev: Option<Tensor> = None;
        for i in (0..n).rev() {
            let lat = self.lateral[i].forward(&feats[i])?;
            let sum = match prev {
                None => lat,
                Some(top) => {
                    let up = upsample_nearest_2x(&top)?;
                    if up.dims() != lat.dims() {
                        candle_core::bail!(
                            "FPN: upsampled p{} {:?} does not match lateral p{} {:?} (input not padded to a multiple of 32?)",
                            i + 3,
                            up.dims(),
                            i + 2,
                            lat.dims()
                        );
                    }
                    (lat + up)?
                }
            };
            levels[i] = Some(self.output[i].forward(&sum)?);
            prev = Some(sum);
        }
        let mut levels: Vec<Tensor> = levels.into_iter().flatten().collect();
        let p6 = subsample(&levels[n - 1], 2)?;
        levels.push(p6);
        for (i, t) in levels.iter().enumerate() {
            trace.record(&format!("fpn.p{}", i + 2), t);
        }
        Ok(FpnOutput { levels })
    }
}

/// Nearest-neighbour 2× upsampling of (N,C,H,W): out[.., i, j] = in[.., i/2, j/2].
///
/// When gradients are tracked it is built from reshape/broadcast ops, whose backward sums the
/// 2×2 copies into the input's existing gradient: candle's `upsample_nearest2d` backward
/// overwrites instead of accumulating when its input has another consumer (as here: the
/// top-down sum also feeds the output conv).
pub fn upsample_nearest_2x(x: &Tensor) -> Result<Tensor> {
    let (n, c, h, w) = x.dims4()?;
    if !x.track_op() {
        return x.upsample_nearest2d(2 * h, 2 * w);
    }
    x.reshape((n, c, h, 1, w, 1))?.broadcast_as((n, c, h, 2, w, 2))?.reshape((n, c, 2 * h, 2 * w))
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    #[test]
    fn upsample_copies_each_value_to_a_2x2_block() -> Result<()> {
        let x = Tensor::arange(0f32, 6., &Device::Cpu)?.reshape((1, 1, 2, 3))?;
        let want = [0., 0., 1., 1., 2., 2.];
        let y = upsample_nearest_2x(&x)?;
        assert_eq!(y.dims(), &[1, 1, 4, 6]);
        let rows = y.squeeze(0)?.squeeze(0)?.to_vec2::<f32>()?;
        assert_eq!(rows[0], want);
        assert_eq!(rows[1], want);
        assert_eq!(rows[2], [3., 3., 4., 4., 5., 5.]);
        // The tracked (differentiable) path gives the same values.
        let v = Var::from_tensor(&x)?;
        let yv = upsample_nearest_2x(v.as_tensor())?;
        let d = (yv - y)?.abs()?.sum_all()?.to_scalar::<f32>()?;
        assert_eq!(d, 0.0);
        Ok(())
    }

    /// A tensor consumed by the upsample AND another op gets the sum of both gradients.
    #[test]
    fn upsample_gradient_accumulates_with_another_consumer() -> Result<()> {
        let dev = Device::Cpu;
        let x = Var::from_tensor(&Tensor::arange(1f32, 7., &dev)?.reshape((1, 1, 2, 3))?)?;
        let up = upsample_nearest_2x(x.as_tensor())?;
        let wu = Tensor::arange(0f32, 24., &dev)?.reshape((1, 1, 4, 6))?;
        // loss = sum(up * wu) + 10 * sum(x)
        let loss = ((up * &wu)?.sum_all()? + (x.as_tensor() * 10.0)?.sum_all()?)?;
        let grads = loss.backward()?;
        let g = grads.get(x.as_tensor()).expect("x has a gradient").flatten_all()?.to_vec1::<f32>()?;
        let wv = wu.flatten_all()?.to_vec1::<f32>()?;
        for i in 0..2 {
            for j in 0..3 {
                let block: f32 = (0..2)
                    .flat_map(|a| (0..2).map(move |b| (a, b)))
                    .map(|(a, b)| wv[(2 * i + a) * 6 + 2 * j + b])
                    .sum();
                assert_eq!(g[i * 3 + j], block + 10.0, "grad at ({i},{j})");
            }
        }
        Ok(())
    }
}
