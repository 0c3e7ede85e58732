//! Gradient checks of the training-path convolution lowerings (candle-op im2col and Winograd
//! F(2×2)) against a direct f64 convolution: d(sum(conv(x, w) · r))/dx and /dw for every conv
//! configuration of the trained ResNet branches, on odd and even non-square sizes including the
//! depth branch's res_2..res_5 map sizes at 480×640; and the values of the f64-sum training
//! path (`TrainingSums::F64`), which the depth branch's gradient parity depends on.

use anyhow::Result;
use candle_core::{DType, Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uoais::ops::conv::{conv2d, ConvPolicy, ConvSpec, TrainingSums};

fn random(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.gen_range(-1.0f32..1.0)).collect()
}

struct Case {
    c: usize,
    h: usize,
    w: usize,
    o: usize,
    k: usize,
    stride: usize,
    pad: usize,
}

/// (grad_x, grad_w) of sum(conv(x, w) · r) by the direct formula in f64.
fn direct(cs: &Case, x: &[f32], w: &[f32], r: &[f32], oh: usize, ow: usize) -> (Vec<f64>, Vec<f64>) {
    let (c, h, wd, o, k, s, p) = (cs.c, cs.h, cs.w, cs.o, cs.k, cs.stride, cs.pad);
    let mut gx = vec![0f64; c * h * wd];
    let mut gw = vec![0f64; o * c * k * k];
    for oc in 0..o {
        for oy in 0..oh {
            for ox in 0..ow {
                let g = r[(oc * oh + oy) * ow + ox] as f64;
                for ic in 0..c {
                    for ky in 0..k {
                        let iy = (oy * s + ky) as isize - p as isize;
                        if iy < 0 || iy >= h as isize {
                            continue;
                        }
                        for kx in 0..k {
                            let ix = (ox * s + kx) as isize - p as isize;
                            if ix < 0 || ix >= wd as isize {
                                continue;
                            }
                            let xi = (ic * h + iy as usize) * wd + ix as usize;
                            let wi = ((oc * c + ic) * k + ky) * k + kx;
                            gw[wi] += g * x[xi] as f64;
                            gx[xi] += g * w[wi] as f64;
                        }
                    }
                }
            }
        }
    }
    (gx, gw)
}

fn max_rel(ours: &Tensor, want: &[f64]) -> Result<f64> {
    let v = ours.flatten_all()?.to_dtype(DType::F64)?.to_vec1::<f64>()?;
    let scale = want.iter().fold(0f64, |m, a| m.max(a.abs())).max(1e-30);
    Ok(v.iter().zip(want).fold(0f64, |m, (a, b)| m.max((a - b).abs())) / scale)
}

const NATIVE: ConvPolicy = ConvPolicy {
    lowering: uoais::ops::conv::Lowering::Native,
    winograd: Some(uoais::ops::conv::Tile::Best),
    trace: false,
    training_precision: uoais::ops::conv::TrainingPrecision::Reference,
};
const IM2COL: ConvPolicy = ConvPolicy { winograd: None, ..NATIVE };

/// The lowerings checked: the default (Winograd / im2col) with both training sums, and im2col.
const VARIANTS: [(ConvPolicy, TrainingSums); 3] = [
    (NATIVE, TrainingSums::F32),
    (NATIVE, TrainingSums::F64),
    (IM2COL, TrainingSums::F32),
];

/// (max rel. error of grad x, of grad w) per entry of [`VARIANTS`].
fn check(cs: &Case) -> Result<Vec<(f64, f64)>> {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let oh = (cs.h + 2 * cs.pad - cs.k) / cs.stride + 1;
    let ow = (cs.w + 2 * cs.pad - cs.k) / cs.stride + 1;
    let x = random(&mut rng, cs.c * cs.h * cs.w);
    let w = random(&mut rng, cs.o * cs.c * cs.k * cs.k);
    let r = random(&mut rng, cs.o * oh * ow);
    let (gx, gw) = direct(cs, &x, &w, &r, oh, ow);
    let xv = Var::from_tensor(&Tensor::from_vec(x, (1, cs.c, cs.h, cs.w), &dev)?)?;
    let wv = Var::from_tensor(&Tensor::from_vec(w, (cs.o, cs.c, cs.k, cs.k), &dev)?)?;
    let rt = Tensor::from_vec(r, (1, cs.o, oh, ow), &dev)?;
    let mut out = Vec::with_capacity(VARIANTS.len());
    for (l, sums) in VARIANTS {
        let spec = ConvSpec::new(cs.stride, cs.pad).with_training_sums(sums);
        let y = conv2d(l, xv.as_tensor(), wv.as_tensor(), None, spec, false)?;
        assert_eq!(y.dims(), &[1, cs.o, oh, ow]);
        let g = (y * &rt)?.sum_all()?.backward()?;
        let ex = max_rel(g.get(xv.as_tensor()).expect("grad x"), &gx)?;
        let ew = max_rel(g.get(wv.as_tensor()).expect("grad w"), &gw)?;
        out.push((ex, ew));
    }
    Ok(out)
}

#[test]
fn training_conv_backward_matches_direct_convolution() -> Result<()> {
    #[rustfmt::skip]
    let cases = [
        // stem 7×7/2 p3, 3 channels: odd non-square and the 480×640 input
        Case { c: 3, h: 37, w: 50, o: 16, k: 7, stride: 2, pad: 3 },
        Case { c: 3, h: 480, w: 640, o: 4, k: 7, stride: 2, pad: 3 },
        // 1×1 stride 2 (STRIDE_IN_1X1 conv1 and shortcut), at res_2→res_3 .. res_4→res_5 sizes, and odd
        Case { c: 8, h: 120, w: 160, o: 6, k: 1, stride: 2, pad: 0 },
        Case { c: 8, h: 30, w: 40, o: 6, k: 1, stride: 2, pad: 0 },
        Case { c: 8, h: 15, w: 21, o: 6, k: 1, stride: 2, pad: 0 },
        // 1×1 stride 1
        Case { c: 16, h: 120, w: 160, o: 8, k: 1, stride: 1, pad: 0 },
        // 3×3 p1 (im2col below 32 channels, Winograd F(2×2) from 32)
        Case { c: 8, h: 120, w: 160, o: 8, k: 3, stride: 1, pad: 1 },
        Case { c: 16, h: 61, w: 80, o: 16, k: 3, stride: 1, pad: 1 },
        Case { c: 32, h: 30, w: 40, o: 32, k: 3, stride: 1, pad: 1 },
        Case { c: 32, h: 15, w: 21, o: 40, k: 3, stride: 1, pad: 1 },
        Case { c: 64, h: 15, w: 20, o: 64, k: 3, stride: 1, pad: 1 },
    ];
    for cs in &cases {
        for ((l, sums), (ex, ew)) in VARIANTS.into_iter().zip(check(cs)?) {
            println!(
                "{l:?} {sums:?} sums, c{} {}×{} o{} k{} s{} p{}: grad x {ex:.2e}, grad w {ew:.2e}",
                cs.c, cs.h, cs.w, cs.o, cs.k, cs.stride, cs.pad
            );
            assert!(ex < 1e-5 && ew < 1e-5, "{l:?}: grad x {ex:.2e}, grad w {ew:.2e}");
        }
    }
    Ok(())
}

/// Max |conv(x, w) − direct f64 conv rounded to f32| over the output, for inputs that track
/// gradients, and the number of outputs whose sign differs from the exact one.
fn value_error(sums: TrainingSums, k: usize, stride: usize, pad: usize) -> Result<(f64, usize)> {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (c, h, w, o) = (16, 23, 30, 32);
    // Like the depth branch: a large common offset (depth − 127.5 ≈ −42) with small variations,
    // and weights whose sum nearly cancels, so outputs are small differences of large terms.
    let x: Vec<f32> = (0..c * h * w).map(|_| -42.0 + rng.gen_range(-2.0f32..2.0)).collect();
    let wt: Vec<f32> = (0..o * c * k * k).map(|_| rng.gen_range(-0.1f32..0.1)).collect();
    let oh = (h + 2 * pad - k) / stride + 1;
    let ow = (w + 2 * pad - k) / stride + 1;
    let xv = Var::from_tensor(&Tensor::from_vec(x.clone(), (1, c, h, w), &dev)?)?;
    let wv = Var::from_tensor(&Tensor::from_vec(wt.clone(), (o, c, k, k), &dev)?)?;
    let spec = ConvSpec::new(stride, pad).with_training_sums(sums);
    let y = conv2d(ConvPolicy::default(), xv.as_tensor(), wv.as_tensor(), None, spec, false)?;
    let y = y.flatten_all()?.to_vec1::<f32>()?;
    let (mut worst, mut signs) = (0f64, 0);
    for oc in 0..o {
        for oy in 0..oh {
            for ox in 0..ow {
                let mut s = 0f64;
                for ic in 0..c {
                    for ky in 0..k {
                        for kx in 0..k {
                            let (iy, ix) = (
                                (oy * stride + ky) as isize - pad as isize,
                                (ox * stride + kx) as isize - pad as isize,
                            );
                            if iy >= 0 && ix >= 0 && (iy as usize) < h && (ix as usize) < w {
                                s += wt[((oc * c + ic) * k + ky) * k + kx] as f64
                                    * x[(ic * h + iy as usize) * w + ix as usize] as f64;
                            }
                        }
                    }
                }
                let got = y[(oc * oh + oy) * ow + ox];
                worst = worst.max((got as f64 - s as f32 as f64).abs());
                signs += usize::from((got > 0.0) != (s as f32 > 0.0));
            }
        }
    }
    Ok((worst, signs))
}

#[test]
fn f64_training_sums_round_each_output_once() -> Result<()> {
    // The stem, a 3×3 (Winograd F(2×2) from 32 channels: none here, so im2col) and 1×1 convs.
    for (k, stride, pad) in [(7, 2, 3), (3, 1, 1), (1, 1, 0), (1, 2, 0)] {
        let (e64, s64) = value_error(TrainingSums::F64, k, stride, pad)?;
        let (e32, s32) = value_error(TrainingSums::F32, k, stride, pad)?;
        println!(
            "k{k} s{stride} p{pad}: f64 sums max|Δ| {e64:.1e} ({s64} signs off), f32 sums {e32:.1e} ({s32} signs off)"
        );
        // At most the ulp of the final f32 rounding (the f64 sum itself is ~1e-15 relative).
        assert!(e64 <= 1e-6 && s64 == 0, "f64 sums: max|Δ| {e64:.2e}, {s64} signs off");
    }
    Ok(())
}
