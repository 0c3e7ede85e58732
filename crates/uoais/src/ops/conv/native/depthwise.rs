//! Depth-wise 3×3 convolution (CG-Net's `ChannelWiseConv`s): candle runs grouped convolutions
//! one group at a time, a direct loop over the planes is much faster on the CPU.

use super::super::ConvSpec;
use candle_core::{Result, Tensor};

/// Whether [`depthwise3x3`] computes `conv(x, weight)` with `spec`: one group per channel,
/// 3×3, stride 1, "same" padding (= dilation), on the CPU.
pub fn depthwise_applies(x: &Tensor, weight: &Tensor, spec: &ConvSpec) -> bool {
    let Ok((_, c, _, _)) = x.dims4() else { return false };
    spec.groups == c
        && c > 1
        && spec.stride == 1
        && spec.padding == spec.dilation
        && weight.dims4().is_ok_and(|d| d == (c, 1, 3, 3))
        && x.device().is_cpu()
        && !x.track_op()
        && !weight.track_op()
}

/// Depth-wise 3×3 convolution, stride 1, zero padding = dilation (same output size).
pub fn depthwise3x3(x: &Tensor, weight: &Tensor, dilation: usize) -> Result<Tensor> {
    let (b, c, h, w) = x.dims4()?;
    let xs = x.to_dtype(candle_core::DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
    let ws = weight.to_dtype(candle_core::DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
    let d = dilation as isize;
    let mut out = vec![0f32; xs.len()];
    for (plane_idx, (src, dst)) in xs.chunks_exact(h * w).zip(out.chunks_exact_mut(h * w)).enumerate() {
        let k = &ws[(plane_idx % c) * 9..(plane_idx % c) * 9 + 9];
        for y in 0..h as isize {
            for ky in 0..3isize {
                let sy = y + (ky - 1) * d;
                if sy < 0 || sy >= h as isize {
                    continue;
                }
                let srow = &src[sy as usize * w..(sy as usize + 1) * w];
                let drow = &mut dst[y as usize * w..(y as usize + 1) * w];
                for kx in 0..3isize {
                    let wk = k[(ky * 3 + kx) as usize];
                    let off = (kx - 1) * d;
                    let x0 = (-off).max(0) as usize;
                    let x1 = (w as isize - off.max(0)).max(0) as usize;
                    for xx in x0..x1 {
                        drow[xx] += wk * srow[(xx as isize + off) as usize];
                    }
                }
            }
        }
    }
    Tensor::from_vec(out, (b, c, h, w), x.device())
}
