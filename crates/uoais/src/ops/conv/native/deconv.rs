//! The 2×2 / stride-2 transposed convolution of the mask heads on raw f32 slices, for inference:
//! per block of input pixels one gemm Wᵀ (Cout·4 × Cin) · X (Cin × pixels) read in place, then
//! each (o, a, b) row is scattered to output pixels (2i + a, 2j + b) with bias (and ReLU).

use super::blocks::{for_each_block, split, SharedOut};
use super::gemm::{sgemm, MatRef};
use super::scratch::with_buffers;
use std::mem::MaybeUninit;

/// `x` (N, Cin, H, W), `weight` (Cin, Cout, 2, 2) (PyTorch layout) → (N, Cout, 2H, 2W).
pub fn conv_transpose2x2(
    (n, cin, h, w): (usize, usize, usize, usize),
    cout: usize,
    x: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
    relu: bool,
) -> Vec<f32> {
    assert_eq!(x.len(), n * cin * h * w, "deconv: input size");
    assert_eq!(weight.len(), cin * cout * 4, "deconv: weight size");
    assert!(bias.is_none_or(|b| b.len() == cout), "deconv: bias size");
    let p = h * w;
    let rows = cout * 4;
    let len = n * cout * 4 * p;
    let mut y: Vec<f32> = Vec::with_capacity(len);
    let out = SharedOut::from_spare(&mut y, len);
    // Wᵀ: row (o, a, b) = column of the row-major Cin × Cout·4 weight.
    let wt = MatRef::transposed(weight, rows, cin, rows);
    // Whole images per block (a pixel row's outputs span two output rows of every channel).
    let per_block = ((1usize << 18) / rows).max(p).div_ceil(p);
    let blocks = split(n, per_block);
    for_each_block(&blocks, |imgs| {
        let pb = imgs.len() * p;
        with_buffers(0, rows * pb, |_, m| {
            for (s, img) in imgs.clone().enumerate() {
                let xb = MatRef::new(&x[img * cin * p..], cin, p, p);
                sgemm(wt, xb, &mut m[s * p..], pb);
            }
            for (s, img) in imgs.clone().enumerate() {
                for o in 0..cout {
                    let b = bias.map_or(0.0, |b| b[o]);
                    // SAFETY: the output planes of image `img` belong to this block only.
                    let dst = unsafe { out.slice((img * cout + o) * 4 * p, 4 * p) };
                    for a in 0..2 {
                        let r0 = &m[(o * 4 + a * 2) * pb + s * p..][..p];
                        let r1 = &m[(o * 4 + a * 2 + 1) * pb + s * p..][..p];
                        for i in 0..h {
                            let d = &mut dst[(2 * i + a) * 2 * w..][..2 * w];
                            interleave(d, &r0[i * w..][..w], &r1[i * w..][..w], b, relu);
                        }
                    }
                }
            }
        })
    });
    // SAFETY: every image's every output plane was written in full.
    unsafe { y.set_len(len) };
    y
}

/// d[2j] = act(e[j] + b), d[2j + 1] = act(f[j] + b).
#[inline(always)]
fn interleave(d: &mut [MaybeUninit<f32>], e: &[f32], f: &[f32], b: f32, relu: bool) {
    let lo = if relu { 0.0 } else { f32::NEG_INFINITY };
    for ((pair, &u), &v) in d.chunks_exact_mut(2).zip(e).zip(f) {
        pair[0] = MaybeUninit::new((u + b).max(lo));
        pair[1] = MaybeUninit::new((v + b).max(lo));
    }
}
