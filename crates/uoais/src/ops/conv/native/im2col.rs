//! General convolution (any kernel, stride, padding, dilation; groups 1) as blocks of im2col
//! columns times the weight matrix, on raw f32 slices, for inference. 1×1 stride-1 convs read
//! the input in place (no columns).

use super::blocks::{for_each_block, split, write_act, write_residual_relu, SharedOut};
use super::gemm::{sgemm, MatRef};
use super::scratch::with_buffers;

/// Shape and hyper-parameters of a convolution.
#[derive(Debug, Clone, Copy)]
pub struct ConvShape {
    pub n: usize,
    pub c: usize,
    pub h: usize,
    pub w: usize,
    pub o: usize,
    pub kh: usize,
    pub kw: usize,
    pub stride: usize,
    pub pad: usize,
    pub dilation: usize,
    pub oh: usize,
    pub ow: usize,
}

/// What is applied to `conv(x, weight) + bias` as it is written out.
#[derive(Debug, Clone, Copy)]
pub enum Epilogue<'a> {
    /// Nothing more, or a ReLU.
    Act { relu: bool },
    /// `relu(· + residual)`, `residual` shaped like the output: a bottleneck's last conv, whose
    /// shortcut sum would otherwise be a second pass over the output.
    ResidualRelu(&'a [f32]),
}

/// `y = epilogue(conv(x, weight) + bias)`; `weight` (O, C, kh, kw) is used as the O × C·kh·kw
/// matrix it already is, columns ordered (c, ky, kx).
pub fn conv(s: ConvShape, x: &[f32], weight: &[f32], bias: Option<&[f32]>, epilogue: Epilogue) -> Vec<f32> {
    let ConvShape { n, c, h, w, o, kh, kw, stride, pad, oh, ow, .. } = s;
    assert_eq!(x.len(), n * c * h * w, "im2col: input size");
    assert_eq!(weight.len(), o * c * kh * kw, "im2col: weight size");
    assert!(bias.is_none_or(|b| b.len() == o), "im2col: bias size");
    let kk = c * kh * kw;
    let p = oh * ow;
    let len = n * o * p;
    if let Epilogue::ResidualRelu(r) = epilogue {
        assert_eq!(r.len(), len, "im2col: residual size");
    }
    let mut y: Vec<f32> = Vec::with_capacity(len);
    let out = SharedOut::from_spare(&mut y, len);
    let direct = kh == 1 && kw == 1 && stride == 1 && pad == 0;
    // Blocks of output pixels (over all images) whose columns are ~2 MB.
    let blocks = split(n * p, ((1usize << 19) / kk).clamp(64, 4096));
    let wmat = MatRef::new(weight, o, kk, kk);
    for_each_block(&blocks, |q| {
        let pb = q.len();
        let cols_len = if direct { 0 } else { kk * pb };
        with_buffers(cols_len, o * pb, |cols, m| {
            if direct {
                // Per image segment: the input's own C × P matrix, columns of the segment.
                for (img, p0, p1, off) in segments(q.clone(), p) {
                    let b = MatRef::new(&x[img * c * p + p0..], c, p1 - p0, p);
                    sgemm(wmat, b, &mut m[off..], pb);
                }
            } else {
                fill_columns(&s, x, q.clone(), cols);
                sgemm(wmat, MatRef::new(cols, kk, pb, pb), m, pb);
            }
            for oc in 0..o {
                let b = bias.map_or(0.0, |b| b[oc]);
                for (img, p0, p1, off) in segments(q.clone(), p) {
                    // SAFETY: pixels q of every channel belong to this block only.
                    let at = (img * o + oc) * p + p0;
                    let dst = unsafe { out.slice(at, p1 - p0) };
                    match epilogue {
                        Epilogue::Act { relu } => write_act(dst, &m[oc * pb + off..], b, relu),
                        Epilogue::ResidualRelu(r) => write_residual_relu(dst, &m[oc * pb + off..], b, &r[at..]),
                    }
                }
            }
        })
    });
    // SAFETY: the blocks cover every pixel, and each writes all channels of its pixels.
    unsafe { y.set_len(len) };
    y
}

/// The pieces of the global pixel range `q` (pixel = img·P + p) that lie in one image:
/// (image, first pixel, end pixel, offset in the block).
pub(super) fn segments(q: std::ops::Range<usize>, p: usize) -> impl Iterator<Item = (usize, usize, usize, usize)> {
    let start = q.start;
    let mut at = q.start;
    std::iter::from_fn(move || {
        if at >= q.end {
            return None;
        }
        let (img, p0) = (at / p, at % p);
        let p1 = (p0 + (q.end - at)).min(p);
        let seg = (img, p0, p1, at - start);
        at += p1 - p0;
        Some(seg)
    })
}

/// cols[(c·kh + ky)·kw + kx][j] = x[img, c, oy·s − pad + ky·d, ox·s − pad + kx·d] (0 outside)
/// for the block's pixels j ↦ (img, oy, ox).
pub(super) fn fill_columns(s: &ConvShape, x: &[f32], q: std::ops::Range<usize>, cols: &mut [f32]) {
    let ConvShape { c, h, w, kh, kw, stride, pad, dilation, oh, ow, .. } = *s;
    let p = oh * ow;
    let pb = q.len();
    for ci in 0..c {
        for ky in 0..kh {
            for kx in 0..kw {
                let row = &mut cols[((ci * kh + ky) * kw + kx) * pb..][..pb];
                let mut j = 0;
                while j < pb {
                    // One output row (img, oy) at a time: ox from `ox0` to the row's end or the block's.
                    let gq = q.start + j;
                    let (img, rest) = (gq / p, gq % p);
                    let (oy, ox0) = (rest / ow, rest % ow);
                    let len = (ow - ox0).min(pb - j);
                    let dst = &mut row[j..j + len];
                    let iy = (oy * stride + ky * dilation) as isize - pad as isize;
                    if iy < 0 || iy >= h as isize {
                        dst.fill(0.0);
                    } else {
                        let src = &x[((img * c + ci) * h + iy as usize) * w..][..w];
                        gather_row(src, dst, ox0, stride, (kx * dilation) as isize - pad as isize);
                    }
                    j += len;
                }
            }
        }
    }
}

/// dst[t] = src[(ox0 + t)·stride + off], 0 where that falls outside `src`.
fn gather_row(src: &[f32], dst: &mut [f32], ox0: usize, stride: usize, off: isize) {
    let (w, s) = (src.len() as isize, stride as isize);
    let first = (ox0 as isize) * s + off;
    // Valid t: 0 ≤ first + t·s < w.
    let lo = if first >= 0 { 0 } else { ((-first) + s - 1) / s };
    let hi = if first >= w { 0 } else { (w - first + s - 1) / s };
    let (lo, hi) = (lo.min(dst.len() as isize) as usize, hi.clamp(0, dst.len() as isize) as usize);
    if lo >= hi {
        dst.fill(0.0);
        return;
    }
    dst[..lo].fill(0.0);
    dst[hi..].fill(0.0);
    let start = (first + lo as isize * s) as usize;
    if stride == 1 {
        dst[lo..hi].copy_from_slice(&src[start..start + (hi - lo)]);
    } else if stride == 2 {
        // The stems and the strided 1×1 convs. Pairs by `chunks_exact` compile to vector
        // shuffles; `step_by` was a scalar loop with a bounds check per element (5 % of the
        // backbone).
        let dst = &mut dst[lo..hi];
        let n = dst.len();
        let pairs = (src.len() - start) / 2;
        let whole = n.min(pairs);
        for (d, pair) in dst[..whole].iter_mut().zip(src[start..start + 2 * whole].chunks_exact(2)) {
            *d = pair[0];
        }
        if whole < n {
            // The last even element has no odd partner inside the row.
            dst[whole] = src[start + 2 * whole];
        }
    } else {
        for (d, v) in dst[lo..hi].iter_mut().zip(src[start..].iter().step_by(stride)) {
            *d = *v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gather_row_matches_strided_indexing_with_zero_padding() {
        for w in [1usize, 2, 7, 8, 15, 16] {
            let src: Vec<f32> = (0..w).map(|i| i as f32 + 1.0).collect();
            for stride in 1..=3usize {
                for off in -3isize..=3 {
                    for ox0 in 0..3usize {
                        for len in [0usize, 1, 3, 8, 9] {
                            let mut dst = vec![f32::NAN; len];
                            gather_row(&src, &mut dst, ox0, stride, off);
                            for (t, &d) in dst.iter().enumerate() {
                                let i = ((ox0 + t) * stride) as isize + off;
                                let want = if (0..w as isize).contains(&i) { src[i as usize] } else { 0.0 };
                                assert_eq!(d, want, "w {w} stride {stride} off {off} ox0 {ox0} t {t}");
                            }
                        }
                    }
                }
            }
        }
    }
}
