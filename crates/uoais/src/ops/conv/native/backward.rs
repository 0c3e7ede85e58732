//! Gradients of the im2col convolution on raw f32 slices, for training:
//! `∂L/∂W = Σ g · colsᵀ` and `∂L/∂x = col2im(Wᵀ · g)`, as gemms over chunks of output pixels,
//! so a backward costs about two forwards — instead of the zero-filled copies and additions
//! candle's autograd makes for every strided view of a view-built conv.
//!
//! Threads split the pixels, not the images: a batch of two images is one block of work for the
//! backbone, and splitting by image left one of two cores idle there. The chunks have a fixed
//! size (never the thread count) and partial sums are added in chunk order, so the gradients —
//! and a resumed training run — are bit-identical with any number of threads.

use super::gemm::{sgemm, sgemm_acc, MatRef};
use super::im2col::{fill_columns, segments, ConvShape};
use super::scratch::with_buffers;
use rayon::prelude::*;
use std::ops::Range;

/// Values of one chunk's columns (kk × pixels) at most: about 16 MB.
const CHUNK_VALUES: usize = 1 << 22;
/// Chunks a conv is split into at least, where it has the pixels (256 per chunk or more).
const MIN_CHUNKS: usize = 4;
/// Values a round of chunks may hold at once (their partial weight gradients or their input
/// gradient columns): about 64 MB.
const ROUND_VALUES: usize = 1 << 24;
/// Chunks per round at most: enough for every core of a large machine.
const ROUND_CHUNKS: usize = 16;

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
    let kk = c * kh * kw;
    let total = n * oh * ow;
    let size = (CHUNK_VALUES / kk.max(1)).min(total.div_ceil(MIN_CHUNKS)).max(256);
    let chunks: Vec<Range<usize>> = (0..total).step_by(size).map(|a| a..(a + size).min(total)).collect();
    let gw = want_w.then(|| weight_grad(&s, x, g, &chunks));
    let gx = want_x.then(|| input_grad(&s, weight, g, &chunks, size));
    (gx, gw)
}

/// 1×1, stride 1, no padding: the input is its own column matrix.
fn reads_in_place(s: &ConvShape) -> bool {
    s.kh == 1 && s.kw == 1 && s.stride == 1 && s.pad == 0
}

/// `Σ_chunks g[:, q] · cols(q)ᵀ`: each round's chunks in parallel, their partials added in order.
fn weight_grad(s: &ConvShape, x: &[f32], g: &[f32], chunks: &[Range<usize>]) -> Vec<f32> {
    let (c, o, p) = (s.c, s.o, s.oh * s.ow);
    let kk = c * s.kh * s.kw;
    let direct = reads_in_place(s);
    // part = g[:, q] · cols(q)ᵀ, overwritten.
    let chunk_grad = |q: &Range<usize>, part: &mut [f32]| {
        let pb = q.len();
        with_buffers(if direct { 0 } else { kk * pb }, 0, |cols, _| {
            if !direct {
                fill_columns(s, x, q.clone(), cols);
            }
            for (i, (img, p0, p1, off)) in segments(q.clone(), p).enumerate() {
                let gi = MatRef::new(&g[img * o * p + p0..], o, p1 - p0, p);
                let cols_t = if direct {
                    MatRef::transposed(&x[img * c * p + p0..], p1 - p0, kk, p)
                } else {
                    MatRef::transposed(&cols[off..], p1 - p0, kk, pb)
                };
                if i == 0 {
                    sgemm(gi, cols_t, part, kk);
                } else {
                    sgemm_acc(gi, cols_t, part, kk);
                }
            }
        });
    };
    let mut gw = vec![0f32; o * kk];
    if let [q] = chunks {
        chunk_grad(q, &mut gw);
        return gw;
    }
    let per_round = (ROUND_VALUES / (o * kk).max(1)).clamp(1, ROUND_CHUNKS);
    let mut parts = vec![vec![0f32; o * kk]; per_round.min(chunks.len())];
    for round in chunks.chunks(per_round) {
        round.par_iter().zip(parts.par_iter_mut()).for_each(|(q, part)| chunk_grad(q, part));
        for part in &parts[..round.len()] {
            gw.iter_mut().zip(part).for_each(|(a, b)| *a += b);
        }
    }
    gw
}

/// `col2im(Wᵀ · g)`: a round's column chunks in parallel, then scattered in parallel over the
/// input planes (each plane gathers from every chunk of its image, in chunk order).
fn input_grad(s: &ConvShape, weight: &[f32], g: &[f32], chunks: &[Range<usize>], size: usize) -> Vec<f32> {
    let (c, o, p) = (s.c, s.o, s.oh * s.ow);
    let kk = c * s.kh * s.kw;
    let wt = MatRef::transposed(weight, kk, o, kk);
    let per_round = (ROUND_VALUES / (kk * size).max(1)).clamp(1, ROUND_CHUNKS);
    let mut bufs: Vec<Vec<f32>> = (0..per_round.min(chunks.len())).map(|_| vec![0f32; kk * size]).collect();
    let mut gx = vec![0f32; s.n * c * s.h * s.w];
    for round in chunks.chunks(per_round) {
        round.par_iter().zip(bufs.par_iter_mut()).for_each(|(q, cols)| {
            for (img, p0, p1, off) in segments(q.clone(), p) {
                sgemm(wt, MatRef::new(&g[img * o * p + p0..], o, p1 - p0, p), &mut cols[off..], q.len());
            }
        });
        let (bufs, first) = (&bufs, round[0].start);
        gx.par_chunks_mut((s.h * s.w).max(1)).enumerate().for_each(|(plane_index, plane)| {
            let (img, ci) = (plane_index / c, plane_index % c);
            // This image's pixels within the round, chunk by chunk (all chunks have `size` pixels
            // but the conv's last).
            let end = ((img + 1) * p).min(round[round.len() - 1].end);
            let mut at = (img * p).max(first);
            while at < end {
                let k = (at - first) / size;
                let (q, cols) = (&round[k], &bufs[k]);
                let stop = q.end.min(end);
                scatter_plane(s, &cols[..kk * q.len()], q.len(), at - q.start, at - img * p..stop - img * p, ci, plane);
                at = stop;
            }
        });
    }
    gx
}

/// The adjoint of `fill_columns` for one input plane: adds, for the output pixels `pixels` of its
/// image (at column `off` of the kk × `pb` column chunk), cols[(ci·kh + ky)·kw + kx][j] into
/// plane[oy·s − pad + ky·d, ox·s − pad + kx·d].
fn scatter_plane(s: &ConvShape, cols: &[f32], pb: usize, off: usize, pixels: Range<usize>, ci: usize, plane: &mut [f32]) {
    let ConvShape { h, w, kh, kw, stride, pad, dilation, ow, .. } = *s;
    for ky in 0..kh {
        for kx in 0..kw {
            let row = &cols[((ci * kh + ky) * kw + kx) * pb + off..][..pixels.len()];
            let shift = (kx * dilation) as isize - pad as isize;
            let mut at = pixels.start;
            while at < pixels.end {
                // One output row (oy) at a time, from ox0 to the row's end or the range's.
                let (oy, ox0) = (at / ow, at % ow);
                let len = (ow - ox0).min(pixels.end - at);
                let iy = (oy * stride + ky * dilation) as isize - pad as isize;
                if iy >= 0 && iy < h as isize {
                    let src = &row[at - pixels.start..][..len];
                    scatter_row(src, &mut plane[iy as usize * w..][..w], ox0, stride, shift);
                }
                at += len;
            }
        }
    }
}

/// dst[(ox0 + t)·stride + off] += src[t] where that lies inside `dst` (the adjoint of
/// `gather_row`).
fn scatter_row(src: &[f32], dst: &mut [f32], ox0: usize, stride: usize, off: isize) {
    let (w, st) = (dst.len() as isize, stride as isize);
    let first = ox0 as isize * st + off;
    let lo = if first >= 0 { 0 } else { (-first + st - 1) / st };
    let hi = if first >= w { 0 } else { (w - first + st - 1) / st };
    let (lo, hi) = (lo.min(src.len() as isize) as usize, hi.clamp(0, src.len() as isize) as usize);
    if lo >= hi {
        return;
    }
    let start = (first + lo as isize * st) as usize;
    if stride == 1 {
        dst[start..start + (hi - lo)].iter_mut().zip(&src[lo..hi]).for_each(|(d, v)| *d += v);
    } else {
        dst[start..].iter_mut().step_by(stride).zip(&src[lo..hi]).for_each(|(d, v)| *d += v);
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn shape(n: usize, c: usize, h: usize, w: usize, o: usize, k: usize, stride: usize, pad: usize) -> ConvShape {
        let out = |len: usize| (len + 2 * pad - k) / stride + 1;
        ConvShape { n, c, h, w, o, kh: k, kw: k, stride, pad, dilation: 1, oh: out(h), ow: out(w) }
    }

    /// The gradients do not depend on the thread count (chunks, not threads, fix the sums), and
    /// chunks that cut through images give the gradients of per-image evaluation.
    #[test]
    fn gradients_are_the_same_with_any_thread_count() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        // 1×1 in place with a chunk ending mid-image; 3×3 whose columns make several chunks.
        for s in [shape(3, 4, 150, 180, 6, 1, 1, 0), shape(2, 40, 60, 70, 8, 3, 1, 1), shape(2, 3, 61, 80, 5, 7, 2, 3)] {
            let mut random = |len: usize| (0..len).map(|_| rng.gen_range(-1.0f32..1.0)).collect::<Vec<_>>();
            let x = random(s.n * s.c * s.h * s.w);
            let wt = random(s.o * s.c * s.kh * s.kw);
            let g = random(s.n * s.o * s.oh * s.ow);
            let run = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                pool.install(|| conv_backward(s, &x, &wt, &g, true, true))
            };
            let one = run(1);
            assert_eq!(one, run(3), "{s:?}: 1 and 3 threads differ");
            // Per image, one image at a time: the same sums up to rounding order.
            let (mut gx, mut gw) = (Vec::new(), vec![0f32; wt.len()]);
            let single = ConvShape { n: 1, ..s };
            for img in 0..s.n {
                let xi = &x[img * s.c * s.h * s.w..][..s.c * s.h * s.w];
                let gi = &g[img * s.o * s.oh * s.ow..][..s.o * s.oh * s.ow];
                let (a, b) = conv_backward(single, xi, &wt, gi, true, true);
                gx.extend(a.unwrap());
                gw.iter_mut().zip(b.unwrap()).for_each(|(t, v)| *t += v);
            }
            let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(u, v)| (u - v).abs() <= 1e-4 * (1.0 + v.abs()));
            assert!(close(one.0.as_ref().unwrap(), &gx), "{s:?}: input gradient");
            assert!(close(one.1.as_ref().unwrap(), &gw), "{s:?}: weight gradient");
        }
    }
}
