//! Inference kernels for [`conv2d`](super::conv2d): Winograd F(2×2)/F(4×4)/F(5×5) for 3×3 stride-1
//! convs and blocked im2col + gemm for the rest, written as tight loops over raw f32 slices.
//! Threads split the output into blocks that each run single-threaded gemms (no barrier per
//! call, no strided candle copies), and bias + ReLU are applied as each block is written.
//!
//! They only run when nothing tracks gradients; training uses the custom op of `tracked.rs`,
//! whose forward and backward are built from the same im2col and gemm.

pub mod backward;
mod blocks;
mod deconv;
mod depthwise;
// Public for the developer crate's machine-speed probe (the same gemm as the kernels').
pub mod gemm;
mod im2col;
pub use depthwise::{depthwise3x3, depthwise_applies};
pub use im2col::{ConvShape, Epilogue};
mod lanes;
mod scratch;
mod winograd;

use super::windows::out_size;
use super::ConvSpec;
use candle_core::{CpuStorage, DType, Device, Result, Storage, Tensor};

/// Winograd tile size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tile {
    F2x2,
    F4x4,
    F5x5,
    /// Whichever size costs least for this shape (see `best_tile`).
    Best,
}

/// The tile [`Tile::Best`] picks: the cheapest by [`winograd::cost`] (F(5×5) for the mask heads'
/// 14×14 batches and the backbone's large maps, F(4×4) for the box head's 7×7 and 30×40 maps,
/// F(2×2) for the small maps of a single image, whose transformed filter would not pay off).
/// Larger tiles round more (F(2×2) like direct convolution, F(4×4) ~3× and F(5×5) ~10× direct's
/// largest error), all far inside the golden fixtures' tolerances, the backbone's chain of 50+ convs
/// included. The next size that would cut the mask heads' multiplies, F(7×7) (2×2 tiles, 26 %
/// fewer), rounds ~25× more than F(5×5) with each point set tried (3e-4 of the output at 256
/// channels, past the golden fixtures' 1e-4 criterion): `scripts/winograd_error.py`.
fn best_tile(s: &winograd::Conv3x3) -> Tile {
    [(Tile::F2x2, 2), (Tile::F4x4, 4), (Tile::F5x5, 5)]
        .into_iter()
        .min_by_key(|&(_, m)| winograd::cost(s, m))
        .map_or(Tile::F2x2, |(tile, _)| tile)
}

/// True if the native kernels can compute this conv: CPU, f32, groups 1, nothing tracked.
pub fn applies(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, spec: &ConvSpec) -> bool {
    spec.groups == 1 && plain_cpu_f32(x) && plain_cpu_f32(weight) && bias.is_none_or(plain_cpu_f32)
}

/// True if the native (raw-slice, inference-only) kernels can read `t`: f32 on the CPU, no
/// gradient tracked.
pub fn plain_cpu_f32(t: &Tensor) -> bool {
    t.device().is_cpu() && t.dtype() == DType::F32 && !t.track_op()
}

/// Runs `f` on the contiguous f32 data of `t` (tracked or not).
pub fn with_data<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> R) -> Result<R> {
    let t = t.contiguous()?;
    let (storage, layout) = t.storage_and_layout();
    match &*storage {
        Storage::Cpu(CpuStorage::F32(v)) => {
            let start = layout.start_offset();
            let data = v
                .get(start..start + t.elem_count())
                .ok_or_else(|| candle_core::Error::Msg("conv: tensor storage shorter than its layout".into()))?;
            Ok(f(data))
        }
        _ => candle_core::bail!("conv: native kernels need f32 CPU tensors"),
    }
}

fn with_bias<R>(bias: Option<&Tensor>, f: impl FnOnce(Option<&[f32]>) -> R) -> Result<R> {
    match bias {
        Some(b) => with_data(b, |b| f(Some(b))),
        None => Ok(f(None)),
    }
}

/// `act(conv3x3(x, weight, padding) + bias)` by Winograd, stride 1.
pub fn winograd_3x3(
    x: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    padding: usize,
    relu: bool,
    tile: Tile,
) -> Result<Tensor> {
    let (n, c, h, w) = x.dims4()?;
    let (o, ci, kh, kw) = weight.dims4()?;
    if (ci, kh, kw) != (c, 3, 3) {
        candle_core::bail!("winograd: weight {:?} for an input of {c} channels", weight.dims());
    }
    out_size(h, 3, 1, padding, 1)?;
    out_size(w, 3, 1, padding, 1)?;
    let s = winograd::Conv3x3 { n, c, h, w, o, pad: padding };
    let (oh, ow) = s.out_hw();
    let tile = match tile {
        Tile::Best => best_tile(&s),
        t => t,
    };
    let y = with_data(x, |xd| {
        with_data(weight, |wd| {
            with_bias(bias, |bd| match tile {
                Tile::F4x4 => winograd::conv3x3::<4, 6, winograd::F4>(s, xd, wd, bd, relu),
                Tile::F5x5 => winograd::conv3x3::<5, 7, winograd::F5>(s, xd, wd, bd, relu),
                _ => winograd::conv3x3::<2, 4, winograd::F2>(s, xd, wd, bd, relu),
            })
        })
    })???;
    Tensor::from_vec(y, (n, o, oh, ow), &Device::Cpu)
}

/// The im2col geometry of `x` (N,C,H,W) convolved with `weight` (O,C,kh,kw).
pub fn im2col_shape(x: (usize, usize, usize, usize), weight: (usize, usize, usize, usize), spec: ConvSpec) -> Result<im2col::ConvShape> {
    let (n, c, h, w) = x;
    let (o, ci, kh, kw) = weight;
    if ci != c || spec.groups != 1 {
        candle_core::bail!("conv2d: input has {c} channels, weight {weight:?} expects {ci} (groups {})", spec.groups);
    }
    let ConvSpec { stride, padding, dilation, .. } = spec;
    let oh = out_size(h, kh, stride, padding, dilation)?;
    let ow = out_size(w, kw, stride, padding, dilation)?;
    Ok(im2col::ConvShape { n, c, h, w, o, kh, kw, stride, pad: padding, dilation, oh, ow })
}

/// `conv(x, weight) + bias` by blocked im2col + gemm on raw slices (sizes as `s`).
pub fn im2col_raw(s: im2col::ConvShape, x: &[f32], weight: &[f32], bias: Option<&[f32]>) -> Vec<f32> {
    im2col::conv(s, x, weight, bias, Epilogue::Act { relu: false })
}

/// `act(conv(x, weight) + bias)` by blocked im2col + gemm.
pub fn im2col(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, spec: ConvSpec, relu: bool) -> Result<Tensor> {
    let s = im2col_shape(x.dims4()?, weight.dims4()?, spec)?;
    let y = with_data(x, |xd| with_data(weight, |wd| with_bias(bias, |bd| im2col::conv(s, xd, wd, bd, Epilogue::Act { relu }))))???;
    Tensor::from_vec(y, (s.n, s.o, s.oh, s.ow), &Device::Cpu)
}

/// `relu(conv(x, weight) + bias + residual)` by blocked im2col + gemm, the residual added as
/// the output is written; `residual` must have the output's shape.
pub fn im2col_residual_relu(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, spec: ConvSpec, residual: &Tensor) -> Result<Tensor> {
    let s = im2col_shape(x.dims4()?, weight.dims4()?, spec)?;
    let out = (s.n, s.o, s.oh, s.ow);
    if residual.dims4()? != out {
        candle_core::bail!("conv: residual {:?} for an output of {out:?}", residual.dims());
    }
    let y = with_data(x, |xd| {
        with_data(weight, |wd| {
            with_bias(bias, |bd| with_data(residual, |rd| im2col::conv(s, xd, wd, bd, Epilogue::ResidualRelu(rd))))
        })
    })????;
    Tensor::from_vec(y, out, &Device::Cpu)
}

/// `act(conv_transpose2d(x, weight, stride 2) + bias)` for a 2×2 kernel; `weight`
/// (Cin, Cout, 2, 2). Shapes are the caller's to check.
pub fn conv_transpose2x2(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, relu: bool) -> Result<Tensor> {
    let (n, cin, h, w) = x.dims4()?;
    let (_, cout, _, _) = weight.dims4()?;
    let y = with_data(x, |xd| {
        with_data(weight, |wd| with_bias(bias, |bd| deconv::conv_transpose2x2((n, cin, h, w), cout, xd, wd, bd, relu)))
    })???;
    Tensor::from_vec(y, (n, cout, 2 * h, 2 * w), &Device::Cpu)
}

/// True if the native kernels can compute this transposed conv (as [`applies`]).
pub fn applies_transposed(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>) -> bool {
    applies(x, weight, bias, &ConvSpec::new(2, 0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// candle's conv2d + bias (+ ReLU): the reference.
    fn reference(x: &Tensor, w: &Tensor, b: &Tensor, spec: ConvSpec, relu: bool) -> Result<Tensor> {
        let y = x.conv2d(w, spec.padding, spec.stride, spec.dilation, 1)?;
        let y = y.broadcast_add(&b.reshape((1, b.elem_count(), 1, 1))?)?;
        if relu {
            y.relu()
        } else {
            Ok(y)
        }
    }

    /// max |ours − ref| / max(1, max |ref|).
    fn rel_diff(ours: &Tensor, theirs: &Tensor) -> Result<f32> {
        assert_eq!(ours.dims(), theirs.dims());
        let d = (ours - theirs)?.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>()?;
        let s = theirs.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>()?.max(1.0);
        Ok(d / s)
    }

    fn inputs(n: usize, c: usize, h: usize, w: usize, o: usize, k: usize) -> Result<(Tensor, Tensor, Tensor)> {
        let dev = Device::Cpu;
        // Non-negative inputs like post-ReLU features, He-scaled weights.
        let x = Tensor::randn(0f32, 1., (n, c, h, w), &dev)?.relu()?;
        let wt = Tensor::randn(0f32, (2.0 / (c * k * k) as f64).sqrt() as f32, (o, c, k, k), &dev)?;
        let b = Tensor::randn(0f32, 0.1, o, &dev)?;
        Ok((x, wt, b))
    }

    #[test]
    fn winograd_tiles_match_candle_conv() -> Result<()> {
        // (n, c, h, w, o, pad): the box head (7×7), mask heads (14×14), odd / non-square
        // backbone-like sizes, no padding, channel counts that are not multiples of 8.
        let cases = [
            (3, 32, 7, 7, 40, 1),
            (2, 48, 14, 14, 32, 1),
            (1, 33, 15, 20, 35, 1),
            (1, 32, 9, 13, 32, 0),
            (2, 40, 5, 6, 36, 1),
            (1, 64, 30, 40, 64, 1),
            // Rows shorter than a vector (3, 4 wide), many small images across blocks.
            (2, 16, 2, 3, 8, 1),
            (5, 24, 3, 4, 16, 1),
            (37, 16, 14, 14, 24, 1),
        ];
        for (n, c, h, w, o, pad) in cases {
            let (x, wt, b) = inputs(n, c, h, w, o, 3)?;
            for relu in [false, true] {
                let want = reference(&x, &wt, &b, ConvSpec::new(1, pad), relu)?;
                for (tile, tol) in [(Tile::F2x2, 2e-6), (Tile::F4x4, 2e-5), (Tile::F5x5, 2e-5), (Tile::Best, 2e-5)] {
                    let got = winograd_3x3(&x, &wt, Some(&b), pad, relu, tile)?;
                    let d = rel_diff(&got, &want)?;
                    println!("winograd {tile:?} {:?} relu {relu}: rel diff {d:.2e}", (n, c, h, w, o, pad));
                    assert!(d <= tol, "{tile:?} {:?}: rel diff {d}", (n, c, h, w, o, pad));
                }
            }
        }
        Ok(())
    }

    #[test]
    fn best_tile_follows_the_shapes_of_the_network() {
        let pick = |n, h, w| best_tile(&winograd::Conv3x3 { n, c: 256, h, w, o: 256, pad: 1 });
        assert_eq!(pick(100, 14, 14), Tile::F5x5, "mask heads");
        assert_eq!(pick(1000, 7, 7), Tile::F4x4, "box head");
        assert_eq!(pick(1, 120, 160), Tile::F5x5, "backbone, stride 4");
        assert_eq!(pick(1, 30, 40), Tile::F4x4, "backbone, stride 16");
        assert_eq!(pick(1, 15, 20), Tile::F2x2, "backbone, stride 32");
        assert_eq!(pick(1, 14, 14), Tile::F2x2, "a single detection's mask head");
    }

    #[test]
    fn winograd_large_tiles_error_stays_small_at_the_widest_head_conv() -> Result<()> {
        // 768 input channels (the occlusion head's guidance conv), 14×14.
        let (x, wt, b) = inputs(2, 768, 14, 14, 16, 3)?;
        let want = reference(&x, &wt, &b, ConvSpec::new(1, 1), false)?;
        for tile in [Tile::F4x4, Tile::F5x5] {
            let got = winograd_3x3(&x, &wt, Some(&b), 1, false, tile)?;
            let d = rel_diff(&got, &want)?;
            println!("winograd {tile:?} at 768 channels: rel diff {d:.2e}");
            assert!(d <= 2e-5, "{tile:?}: rel diff {d}");
        }
        Ok(())
    }

    #[test]
    fn im2col_matches_candle_conv() -> Result<()> {
        // (n, c, h, w, o, k, stride, pad, dilation): stem-like 7×7/2, 3×3 strided and dilated,
        // 1×1 direct (several images: segments cross image boundaries), 1×1 strided.
        let cases = [
            (1, 3, 17, 22, 8, 7, 2, 3, 1),
            (2, 5, 14, 14, 6, 3, 2, 1, 1),
            (1, 6, 9, 11, 4, 3, 1, 2, 2),
            (3, 6, 9, 11, 7, 1, 1, 0, 1),
            (2, 6, 8, 12, 7, 1, 2, 0, 1),
            (1, 4, 6, 6, 5, 3, 1, 0, 1),
            (40, 16, 7, 7, 9, 1, 1, 0, 1),
        ];
        for (n, c, h, w, o, k, s, p, d) in cases {
            let (x, wt, b) = inputs(n, c, h, w, o, k)?;
            let spec = ConvSpec { dilation: d, ..ConvSpec::new(s, p) };
            for relu in [false, true] {
                let want = reference(&x, &wt, &b, spec, relu)?;
                let got = im2col(&x, &wt, Some(&b), spec, relu)?;
                let diff = rel_diff(&got, &want)?;
                println!("im2col {:?} relu {relu}: rel diff {diff:.2e}", (n, c, h, w, o, k, s, p, d));
                assert!(diff <= 2e-6, "{:?}: rel diff {diff}", (n, c, h, w, o, k, s, p, d));
            }
            let no_bias = im2col(&x, &wt, None, spec, false)?;
            assert!(rel_diff(&no_bias, &x.conv2d(&wt, p, s, d, 1)?)? <= 2e-6);
        }
        Ok(())
    }

    #[test]
    fn native_kernels_only_apply_without_gradient_tracking() -> Result<()> {
        let dev = Device::Cpu;
        let x = Tensor::zeros((1, 2, 4, 4), DType::F32, &dev)?;
        let w = candle_core::Var::zeros((2, 2, 3, 3), DType::F32, &dev)?;
        let spec = ConvSpec::new(1, 1);
        assert!(applies(&x, &w.as_tensor().detach(), None, &spec));
        assert!(!applies(&x, w.as_tensor(), None, &spec));
        assert!(!applies(&x.to_dtype(DType::F64)?, &w.as_tensor().detach(), None, &spec));
        Ok(())
    }
}
