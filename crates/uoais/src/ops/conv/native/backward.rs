//! Gradients of the im2col convolution on raw f32 slices, for training:
//! `∂L/∂W = Σ_images g · colsᵀ` and `∂L/∂x = col2im(Wᵀ · g)`, both as gemms over blocks of
//! whole images, so a backward costs about two forwards — instead of the zero-filled copies and
//! additions candle's autograd makes for every strided view of a view-built conv.

use super::gemm::{sgemm, MatRef};
use super::im2col::{fill_columns, ConvShape};
use rayon::prelude::*;

/// Gradients w.r.t. the input (N·C·H·W) and the weight (O·C·kh·kw) of `conv(x, weight)` given
/// the output gradient `g` (N·O·oh·ow); each only when asked for.
pub fn conv_backward(
    s: ConvShape,
    x: &[f32],
    weight: &[f32],
    g: &[f32],
    want_x: bool,
    want_w: bool,
) -> (Option<Vec<f32>>, Option<Vec<f32>>) {
    let ConvShape { n, c, h, w, o, kh, kw, oh, ow, .. } = s;
    assert_eq!(x.len(), n * c * h * w, "conv backward: input size");
    assert_eq!(weight.len(), o * c * kh * kw, "conv backward: weight size");
    assert_eq!(g.len(), n * o * oh * ow, "conv backward: gradient size");
    let (kk, p) = (c * kh * kw, oh * ow);
    // Images per block: columns of about 4 M values (16 MB), at least one image.
    let per_block = ((1usize << 22) / (kk * p).max(1)).clamp(1, n.max(1));
    let blocks: Vec<std::ops::Range<usize>> = (0..n).step_by(per_block).map(|i| i..(i + per_block).min(n)).collect();
    let mut gx = want_x.then(|| vec![0f32; n * c * h * w]);
    let block_gw = |imgs: std::ops::Range<usize>, gx_block: Option<&mut [f32]>| -> Option<Vec<f32>> {
        let pb = imgs.len() * p;
        let mut gw = want_w.then(|| vec![0f32; o * kk]);
        if let Some(gw) = gw.as_mut() {
            let mut cols = vec![0f32; kk * pb];
            fill_columns(&s, x, imgs.start * p..imgs.end * p, &mut cols);
            let mut part = vec![0f32; o * kk];
            for (i, img) in imgs.clone().enumerate() {
                let gi = MatRef::new(&g[img * o * p..], o, p, p);
                sgemm(gi, MatRef::transposed(&cols[i * p..], p, kk, pb), &mut part, kk);
                gw.iter_mut().zip(&part).for_each(|(a, b)| *a += b);
            }
        }
        if let Some(gxb) = gx_block {
            let mut gcols = vec![0f32; kk * pb];
            let wt = MatRef::transposed(weight, kk, o, kk);
            for (i, img) in imgs.clone().enumerate() {
                sgemm(wt, MatRef::new(&g[img * o * p..], o, p, p), &mut gcols[i * p..], pb);
            }
            scatter_columns(&s, &gcols, imgs.len(), gxb);
        }
        gw
    };
    let chunk = per_block * c * h * w;
    let parts: Vec<Option<Vec<f32>>> = match gx.as_mut() {
        Some(gx) => gx.par_chunks_mut(chunk).zip(blocks.par_iter()).map(|(gxb, r)| block_gw(r.clone(), Some(gxb))).collect(),
        None => blocks.par_iter().map(|r| block_gw(r.clone(), None)).collect(),
    };
    let gw = want_w.then(|| {
        let mut sum = vec![0f32; o * kk];
        for part in parts.into_iter().flatten() {
            sum.iter_mut().zip(&part).for_each(|(a, b)| *a += b);
        }
        sum
    });
    (gx, gw)
}

/// Gradient w.r.t. a per-channel bias: the sum of `g` (N·O·plane) over images and pixels,
/// accumulated in f64.
pub fn bias_backward(g: &[f32], o: usize, plane: usize) -> Vec<f32> {
    let mut sums = vec![0f64; o];
    for (k, chunk) in g.chunks(plane.max(1)).enumerate() {
        sums[k % o] += chunk.iter().map(|&v| v as f64).sum::<f64>();
    }
    sums.into_iter().map(|v| v as f32).collect()
}

/// The adjoint of `fill_columns` for `images` whole images from the block's first: adds
/// cols[(c·kh + ky)·kw + kx][j] into gx[img, c, oy·s − pad + ky·d, ox·s − pad + kx·d].
fn scatter_columns(s: &ConvShape, cols: &[f32], images: usize, gx: &mut [f32]) {
    let ConvShape { c, h, w, kh, kw, stride, pad, dilation, oh, ow, .. } = *s;
    let pb = images * oh * ow;
    for ci in 0..c {
        for ky in 0..kh {
            for kx in 0..kw {
                let row = &cols[((ci * kh + ky) * kw + kx) * pb..][..pb];
                let off = (kx * dilation) as isize - pad as isize;
                for img in 0..images {
                    let plane = &mut gx[(img * c + ci) * h * w..][..h * w];
                    for oy in 0..oh {
                        let iy = (oy * stride + ky * dilation) as isize - pad as isize;
                        if iy < 0 || iy >= h as isize {
                            continue;
                        }
                        let dst = &mut plane[iy as usize * w..][..w];
                        let src = &row[(img * oh + oy) * ow..][..ow];
                        for (ox, &v) in src.iter().enumerate() {
                            let ix = (ox * stride) as isize + off;
                            if ix >= 0 && ix < w as isize {
                                dst[ix as usize] += v;
                            }
                        }
                    }
                }
            }
        }
    }
}
