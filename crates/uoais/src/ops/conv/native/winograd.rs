//! Winograd F(m×m, 3×3) convolution (Lavin & Gray 2015) on raw f32 slices, for inference.
//!
//! Per block of tile rows: input transform V = Bᵀ d B of every α×α input tile (α = m + 2),
//! α² gemms M_k = U_k · V_k over the channels (U = G g Gᵀ, the filter transform), output
//! transform Y = Aᵀ M A with bias and ReLU, written straight into the output. A tile costs α²
//! multiplies per channel pair instead of 9m²: F(2×2) 16 for 4 outputs, F(4×4) 36 for 16.
//! The transforms are written out as formulas on [`V8`] (eight tiles at a time) and compiled for
//! AVX2 + FMA where the CPU has them.

use super::blocks::{for_each_block, split, SharedOut};
use super::gemm::{sgemm, MatRef};
use super::lanes::{has_avx2_fma, LANES, V8};
#[cfg(target_arch = "x86_64")]
use super::lanes::transpose8;
use super::scratch::with_buffers;
use rayon::prelude::*;
use std::mem::MaybeUninit;

/// One Winograd variant F(M×M, 3×3), A = M + 2, by its transform matrices.
pub trait Tile<const M: usize, const A: usize>: Sync {
    /// Bᵀ (A×A): the input transform.
    const BT: [[f32; A]; A];
    /// G (A×3): the filter transform.
    const G: [[f32; 3]; A];
    /// Aᵀ (M×A): the output transform.
    const AT: [[f32; A]; M];

    /// Bᵀ d for one column of input taps.
    #[inline(always)]
    fn input(d: [V8; A]) -> [V8; A] {
        apply(&Self::BT, d)
    }

    /// Aᵀ m for one column of products.
    #[inline(always)]
    fn output(m: [V8; A]) -> [V8; M] {
        apply(&Self::AT, m)
    }
}

/// `mat · v` for a constant matrix: the loops unroll and the zero entries fold away.
#[inline(always)]
fn apply<const R: usize, const C: usize>(mat: &[[f32; C]; R], v: [V8; C]) -> [V8; R] {
    std::array::from_fn(|i| {
        let mut acc = V8::default();
        for (j, x) in v.iter().enumerate() {
            let c = mat[i][j];
            if c == 1.0 {
                acc = acc + *x;
            } else if c == -1.0 {
                acc = acc - *x;
            } else if c != 0.0 {
                acc = acc + *x * c;
            }
        }
        acc
    })
}

/// F(2×2, 3×3): exact in binary (±1, ½), error like direct convolution.
pub struct F2;

impl Tile<2, 4> for F2 {
    const BT: [[f32; 4]; 4] =
        [[1.0, 0.0, -1.0, 0.0], [0.0, 1.0, 1.0, 0.0], [0.0, -1.0, 1.0, 0.0], [0.0, 1.0, 0.0, -1.0]];
    const G: [[f32; 3]; 4] = [[1.0, 0.0, 0.0], [0.5, 0.5, 0.5], [0.5, -0.5, 0.5], [0.0, 0.0, 1.0]];
    const AT: [[f32; 4]; 2] = [[1.0, 1.0, 1.0, 0.0], [0.0, 1.0, -1.0, -1.0]];

    #[inline(always)]
    fn input([d0, d1, d2, d3]: [V8; 4]) -> [V8; 4] {
        [d0 - d2, d1 + d2, d2 - d1, d1 - d3]
    }

    #[inline(always)]
    fn output([m0, m1, m2, m3]: [V8; 4]) -> [V8; 2] {
        [m0 + m1 + m2, m1 - m2 - m3]
    }
}

/// F(4×4, 3×3), interpolation points 0, ±1, ½, −2, ∞ (Toom–Cook construction, each row of Bᵀ
/// scaled to small integers, so the input transform's coefficients are exact): 2.25 multiplies
/// per output. About 3× the largest rounding error of direct convolution, where the usual points
/// 0, ±1, ±2 give 8× at the same cost (`scripts/winograd_error.py`).
pub struct F4;

impl Tile<4, 6> for F4 {
    const BT: [[f32; 6]; 6] = [
        [2.0, -3.0, -4.0, 3.0, 2.0, 0.0],
        [0.0, -2.0, 1.0, 5.0, 2.0, 0.0],
        [0.0, -2.0, 5.0, -1.0, -2.0, 0.0],
        [0.0, 2.0, 1.0, -2.0, -1.0, 0.0],
        [0.0, 1.0, -2.0, -1.0, 2.0, 0.0],
        [0.0, 2.0, -3.0, -4.0, 3.0, 2.0],
    ];
    const G: [[f32; 3]; 6] = [
        [1.0 / 2.0, 0.0, 0.0],
        [1.0 / 6.0, 1.0 / 6.0, 1.0 / 6.0],
        [1.0 / 6.0, -1.0 / 6.0, 1.0 / 6.0],
        [16.0 / 15.0, 8.0 / 15.0, 4.0 / 15.0],
        [1.0 / 30.0, -1.0 / 15.0, 2.0 / 15.0],
        [0.0, 0.0, 1.0 / 2.0],
    ];
    const AT: [[f32; 6]; 4] = [
        [1.0, 1.0, 1.0, 1.0, 1.0, 0.0],
        [0.0, 1.0, -1.0, 1.0 / 2.0, -2.0, 0.0],
        [0.0, 1.0, 1.0, 1.0 / 4.0, 4.0, 0.0],
        [0.0, 1.0, -1.0, 1.0 / 8.0, -8.0, 1.0],
    ];

    // BT and AT with their common subexpressions shared.
    #[inline(always)]
    fn input([d0, d1, d2, d3, d4, d5]: [V8; 6]) -> [V8; 6] {
        let (u, v) = (d1 - d3, d2 - d4);
        [
            (d0 + d4) * 2.0 - u * 3.0 - d2 * 4.0,
            (d4 - d1) * 2.0 + d2 + d3 * 5.0,
            d2 * 5.0 - (d1 + d4) * 2.0 - d3,
            u * 2.0 + v,
            u - v * 2.0,
            (d1 + d5) * 2.0 - v * 3.0 - d3 * 4.0,
        ]
    }

    #[inline(always)]
    fn output([m0, m1, m2, m3, m4, m5]: [V8; 6]) -> [V8; 4] {
        let (p12, n12) = (m1 + m2, m1 - m2);
        [m0 + p12 + m3 + m4, n12 + m3 * 0.5 - m4 * 2.0, p12 + m3 * 0.25 + m4 * 4.0, n12 + m3 * 0.125 - m4 * 8.0 + m5]
    }
}

/// F(5×5, 3×3), points 0, ±1, ±½, −2, ∞ (Toom–Cook construction): about 3× the largest rounding
/// error of F(4×4), 1.96 multiplies per output; 14×14 (the mask heads) is 3×3 tiles with little
/// waste where F(4×4) needs 4×4.
pub struct F5;

impl Tile<5, 7> for F5 {
    const BT: [[f32; 7]; 7] = [
        [1.0 / 2.0, 1.0 / 4.0, -5.0 / 2.0, -5.0 / 4.0, 2.0, 1.0, 0.0],
        [0.0, -1.0 / 2.0, -3.0 / 4.0, 7.0 / 4.0, 3.0, 1.0, 0.0],
        [0.0, 1.0 / 2.0, -1.0 / 4.0, -9.0 / 4.0, 1.0, 1.0, 0.0],
        [0.0, -1.0, -5.0 / 2.0, 0.0, 5.0 / 2.0, 1.0, 0.0],
        [0.0, 1.0, -3.0 / 2.0, -2.0, 3.0 / 2.0, 1.0, 0.0],
        [0.0, 1.0 / 4.0, 0.0, -5.0 / 4.0, 0.0, 1.0, 0.0],
        [0.0, 1.0 / 2.0, 1.0 / 4.0, -5.0 / 2.0, -5.0 / 4.0, 2.0, 1.0],
    ];
    const G: [[f32; 3]; 7] = [
        [2.0, 0.0, 0.0],
        [2.0 / 9.0, 2.0 / 9.0, 2.0 / 9.0],
        [2.0 / 3.0, -2.0 / 3.0, 2.0 / 3.0],
        [-16.0 / 15.0, -8.0 / 15.0, -4.0 / 15.0],
        [-16.0 / 9.0, 8.0 / 9.0, -4.0 / 9.0],
        [-2.0 / 45.0, 4.0 / 45.0, -8.0 / 45.0],
        [0.0, 0.0, 1.0],
    ];
    const AT: [[f32; 7]; 5] = [
        [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0],
        [0.0, 1.0, -1.0, 1.0 / 2.0, -1.0 / 2.0, -2.0, 0.0],
        [0.0, 1.0, 1.0, 1.0 / 4.0, 1.0 / 4.0, 4.0, 0.0],
        [0.0, 1.0, -1.0, 1.0 / 8.0, -1.0 / 8.0, -8.0, 0.0],
        [0.0, 1.0, 1.0, 1.0 / 16.0, 1.0 / 16.0, 16.0, 1.0],
    ];

    #[inline(always)]
    fn input([d0, d1, d2, d3, d4, d5, d6]: [V8; 7]) -> [V8; 7] {
        [
            d0 * 0.5 + d1 * 0.25 - d2 * 2.5 - d3 * 1.25 + d4 * 2.0 + d5,
            d4 * 3.0 - d1 * 0.5 - d2 * 0.75 + d3 * 1.75 + d5,
            d1 * 0.5 - d2 * 0.25 - d3 * 2.25 + d4 + d5,
            (d4 - d2) * 2.5 - d1 + d5,
            d1 - d3 * 2.0 + (d4 - d2) * 1.5 + d5,
            d1 * 0.25 - d3 * 1.25 + d5,
            d1 * 0.5 + d2 * 0.25 - d3 * 2.5 - d4 * 1.25 + d5 * 2.0 + d6,
        ]
    }

    #[inline(always)]
    fn output([m0, m1, m2, m3, m4, m5, m6]: [V8; 7]) -> [V8; 5] {
        let (p12, n12) = (m1 + m2, m1 - m2);
        let (p34, n34) = (m3 + m4, m3 - m4);
        [
            m0 + p12 + p34 + m5,
            n12 + n34 * 0.5 - m5 * 2.0,
            p12 + p34 * 0.25 + m5 * 4.0,
            n12 + n34 * 0.125 - m5 * 8.0,
            p12 + p34 * 0.0625 + m5 * 16.0 + m6,
        ]
    }
}

/// Shape of a 3×3 / stride-1 convolution.
#[derive(Debug, Clone, Copy)]
pub struct Conv3x3 {
    pub n: usize,
    pub c: usize,
    pub h: usize,
    pub w: usize,
    pub o: usize,
    pub pad: usize,
}

impl Conv3x3 {
    pub fn out_hw(&self) -> (usize, usize) {
        (self.h + 2 * self.pad - 2, self.w + 2 * self.pad - 2)
    }
}

/// What the filter transform, and reading its result once per block, costs, in tiles' worth of
/// gemm (measured: single-image 512- and 256-channel convs at 15×20 and 30×40, F(2×2) against
/// F(4×4) and F(5×5), put it at 45–70).
const FILTER_TILES: usize = 64;

/// Relative cost of tile size `m` per channel pair: α² · (tiles + the filter transform's share).
/// Larger tiles need fewer multiplies per output but a larger transformed filter, which small
/// maps cannot amortise.
pub fn cost(s: &Conv3x3, m: usize) -> usize {
    let (oh, ow) = s.out_hw();
    (m + 2) * (m + 2) * (s.n * oh.div_ceil(m) * ow.div_ceil(m) + FILTER_TILES)
}

/// Where tiles are: tile rows g = (image, i) of `tw` tiles each.
struct Geometry {
    s: Conv3x3,
    th: usize,
    tw: usize,
    oh: usize,
    ow: usize,
}

impl Geometry {
    fn new<const M: usize>(s: Conv3x3) -> Self {
        let (oh, ow) = s.out_hw();
        Geometry { s, th: oh.div_ceil(M), tw: ow.div_ceil(M), oh, ow }
    }
}

/// `y = act(conv3x3(x, weight) + bias)`; `x` (N,C,H,W), `weight` (O,C,3,3), result (N,O,OH,OW).
/// Needs H + 2·pad ≥ 3 and W + 2·pad ≥ 3.
pub fn conv3x3<const M: usize, const A: usize, T: Tile<M, A>>(
    s: Conv3x3,
    x: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
    relu: bool,
) -> Vec<f32> {
    let Conv3x3 { n, c, h, w, o, .. } = s;
    assert_eq!(x.len(), n * c * h * w, "winograd: input size");
    assert_eq!(weight.len(), o * c * 9, "winograd: weight size");
    assert!(bias.is_none_or(|b| b.len() == o), "winograd: bias size");
    let geo = Geometry::new::<M>(s);
    let Geometry { th, tw, oh, ow, .. } = geo;
    let k = A * A;
    let u = filter_transform::<M, A, T>(weight, o, c);
    let len = n * o * oh * ow;
    let mut y: Vec<f32> = Vec::with_capacity(len);
    let out = SharedOut::from_spare(&mut y, len);
    // Blocks of whole tile rows whose transformed input is ~4 MB (cache-sized gemm operands).
    let tiles_target = ((1usize << 20) / (k * c)).clamp(16, 1024);
    // Whole tile rows, the tile count a multiple of 16 (the gemm's register tile) where that
    // still leaves a block for every thread.
    let unit = 16 / gcd(tw, 16);
    let per_thread = (n * th).div_ceil(rayon::current_num_threads().max(1));
    let rows_target = ((tiles_target / tw).max(1).div_ceil(unit) * unit).min(per_thread);
    let blocks = split(n * th, rows_target);
    let avx2 = has_avx2_fma();
    for_each_block(&blocks, |rows| {
        let tb = rows.len() * tw;
        let tbp = padded(tb);
        with_buffers(c * k * tbp, o * k * tbp, |v, m| {
            if avx2 {
                // SAFETY: the CPU has AVX2 and FMA.
                unsafe { input_transform_avx2::<M, A, T>(&geo, x, rows.clone(), v) }
            } else {
                input_transform::<M, A, T, false>(&geo, x, rows.clone(), v)
            }
            for kk in 0..k {
                let uk = MatRef::new(&u[kk * c..], o, c, k * c);
                let vk = MatRef::new(&v[kk * tbp..], c, tb, k * tbp);
                sgemm(uk, vk, &mut m[kk * tbp..], k * tbp);
            }
            if avx2 {
                // SAFETY: as above.
                unsafe { output_transform_avx2::<M, A, T>(&geo, m, rows, bias, relu, &out) }
            } else {
                output_transform::<M, A, T>(&geo, m, rows, bias, relu, &out)
            }
        })
    });
    // SAFETY: the blocks cover every tile row, and each writes all output pixels of its rows.
    unsafe { y.set_len(len) };
    y
}

/// The row length of the transformed tiles of a block: `tb` rounded up to whole [`V8`]s, so the
/// transforms load and store full vectors (the columns past `tb` are never read as results).
fn padded(tb: usize) -> usize {
    tb.next_multiple_of(LANES)
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// U laid out [o][ξ·A+ν][c] (so U_k is an O×C matrix with row stride A²·C).
fn filter_transform<const M: usize, const A: usize, T: Tile<M, A>>(weight: &[f32], o: usize, c: usize) -> Vec<f32> {
    let k = A * A;
    // Not zeroed first: every element is written below (zeroing would write up to 49·768²
    // floats once more per call).
    let mut u: Vec<f32> = Vec::with_capacity(o * k * c);
    let avx2 = has_avx2_fma();
    u.spare_capacity_mut()[..o * k * c].par_chunks_mut(k * c).enumerate().for_each(|(oc, uo)| {
        let w = &weight[oc * c * 9..][..c * 9];
        if avx2 {
            // SAFETY: the CPU has AVX2 and FMA.
            unsafe { filter_transform_avx2::<M, A, T>(w, c, uo) }
        } else {
            filter_transform_one::<M, A, T>(w, c, uo)
        }
    });
    // SAFETY: filter_transform_one wrote all k·c elements of every output channel's chunk.
    unsafe { u.set_len(o * k * c) };
    u
}

#[target_feature(enable = "avx2,fma")]
unsafe fn filter_transform_avx2<const M: usize, const A: usize, T: Tile<M, A>>(w: &[f32], c: usize, uo: &mut [MaybeUninit<f32>]) {
    filter_transform_one::<M, A, T>(w, c, uo)
}

/// G g Gᵀ for the C filters of one output channel (`w`: C×9), eight channels at a time; writes
/// all A²·C elements of `uo`.
#[inline(always)]
fn filter_transform_one<const M: usize, const A: usize, T: Tile<M, A>>(w: &[f32], c: usize, uo: &mut [MaybeUninit<f32>]) {
    for c0 in (0..c).step_by(LANES) {
        let lanes = LANES.min(c - c0);
        let mut g = [V8::default(); 9];
        for l in 0..lanes {
            for (i, gv) in g.iter_mut().enumerate() {
                gv.0[l] = w[(c0 + l) * 9 + i];
            }
        }
        // t = G g (A×3), then t Gᵀ (A×A).
        let mut t = [[V8::default(); 3]; A];
        for (xi, row) in t.iter_mut().enumerate() {
            for (x, tv) in row.iter_mut().enumerate() {
                *tv = g[x] * T::G[xi][0] + g[3 + x] * T::G[xi][1] + g[6 + x] * T::G[xi][2];
            }
        }
        for (xi, row) in t.iter().enumerate() {
            for nu in 0..A {
                let v = row[0] * T::G[nu][0] + row[1] * T::G[nu][1] + row[2] * T::G[nu][2];
                let dst = &mut uo[(xi * A + nu) * c + c0..][..lanes];
                if let Ok(dst) = <&mut [MaybeUninit<f32>; LANES]>::try_from(&mut *dst) {
                    // Whole vectors as one store (the loop below becomes a memcpy call).
                    *dst = v.0.map(MaybeUninit::new);
                } else {
                    dst.iter_mut().zip(&v.0).for_each(|(d, s)| {
                        d.write(*s);
                    });
                }
            }
        }
    }
}

#[target_feature(enable = "avx2,fma")]
unsafe fn input_transform_avx2<const M: usize, const A: usize, T: Tile<M, A>>(
    geo: &Geometry,
    x: &[f32],
    rows: std::ops::Range<usize>,
    v: &mut [f32],
) {
    input_transform::<M, A, T, true>(geo, x, rows, v)
}

#[target_feature(enable = "avx2,fma")]
unsafe fn output_transform_avx2<const M: usize, const A: usize, T: Tile<M, A>>(
    geo: &Geometry,
    m: &[f32],
    rows: std::ops::Range<usize>,
    bias: Option<&[f32]>,
    relu: bool,
    out: &SharedOut,
) {
    output_transform::<M, A, T>(geo, m, rows, bias, relu, out)
}

/// V for the tiles of tile rows `rows`, laid out [c][ξ·A+ν][tile] with rows of
/// [`padded`]`(tiles)`, tiles numbered row-major within the block; eight consecutive tiles
/// (across tile rows) are transformed together, their taps loaded a window row at a time and
/// transposed into lanes; `SIMD` (only where the CPU has AVX2) transposes by [`transpose8`].
#[inline(always)]
fn input_transform<const M: usize, const A: usize, T: Tile<M, A>, const SIMD: bool>(
    geo: &Geometry,
    x: &[f32],
    rows: std::ops::Range<usize>,
    v: &mut [f32],
) {
    const { assert!(A <= LANES, "a tile's window row fits in one vector") };
    let Conv3x3 { c, h, w, pad, .. } = geo.s;
    let (th, tw) = (geo.th, geo.tw);
    let nrows = rows.len();
    let tb = nrows * tw;
    let tbp = padded(tb);
    let k = A * A;
    // Per tile row, its A input rows zero-padded to columns −pad .. M·tw + 2 − pad. The zeros
    // (padding columns, rows outside the image) are the same for every channel, so they are
    // written once and only the image rows are copied per channel.
    let wp = M * tw + 2;
    let strip_len = A * wp;
    // One vector of zeros past the end: the transposed loads read LANES ≥ A taps per row.
    let mut strips = vec![0f32; nrows * strip_len + LANES];
    // (offset in `strips`, offset in a channel plane's image) of every image row a strip holds.
    let mut copies = Vec::with_capacity(nrows * A);
    for (r, g) in rows.enumerate() {
        let (img, i) = (g / th, g % th);
        for y in 0..A {
            let iy = (M * i + y) as isize - pad as isize;
            if (0..h as isize).contains(&iy) {
                copies.push((r * strip_len + y * wp + pad, (img * c * h + iy as usize) * w));
            }
        }
    }
    // Offset of each tile's top-left tap in `strips`; the padding tiles repeat tile 0.
    let base: Vec<usize> = (0..tbp).map(|t| if t < tb { (t / tw) * strip_len + M * (t % tw) } else { 0 }).collect();
    for ci in 0..c {
        for &(dst, src) in &copies {
            copy_row(&mut strips[dst..dst + w], &x[src + ci * h * w..][..w]);
        }
        let vc = &mut v[ci * k * tbp..][..k * tbp];
        for t0 in (0..tbp).step_by(LANES) {
            let base = &base[t0..t0 + LANES];
            // d[y][x]: tap (y, x) of the eight tiles, from their window rows loaded as vectors
            // and transposed. Not zeroed first (a memset call per channel and vector of tiles):
            // every row is written below.
            let mut d = MaybeUninit::<[[V8; LANES]; A]>::uninit();
            let rows_out = d.as_mut_ptr().cast::<[V8; LANES]>();
            for y in 0..A {
                let mut rows = [V8::default(); LANES];
                for (r, &b) in rows.iter_mut().zip(base) {
                    *r = V8::load(&strips[b + y * wp..], LANES);
                }
                // SAFETY: row y < A of `d`.
                unsafe { rows_out.add(y).write(transpose::<SIMD>(rows)) };
            }
            // SAFETY: all A rows were written.
            let d = unsafe { d.assume_init() };
            // Along y for every column x, then along x: V[ξ][ν].
            let mut t = [[V8::default(); A]; A]; // t[ξ][x]
            for xx in 0..A {
                let mut taps = [V8::default(); A];
                for (y, tap) in taps.iter_mut().enumerate() {
                    *tap = d[y][xx];
                }
                let col = T::input(taps);
                for xi in 0..A {
                    t[xi][xx] = col[xi];
                }
            }
            for (xi, trow) in t.iter().enumerate() {
                let vrow = T::input(*trow);
                for (nu, vv) in vrow.iter().enumerate() {
                    vv.store(&mut vc[(xi * A + nu) * tbp + t0..], LANES);
                }
            }
        }
    }
}

/// The 8×8 transpose: by [`transpose8`] if `SIMD` (set only where the CPU has AVX2), else by
/// plain loops.
#[inline(always)]
fn transpose<const SIMD: bool>(rows: [V8; LANES]) -> [V8; LANES] {
    #[cfg(target_arch = "x86_64")]
    if SIMD {
        // SAFETY: only input_transform_avx2, which runs where the CPU has AVX2, sets SIMD.
        return unsafe { transpose8(rows) };
    }
    let mut out = [V8::default(); LANES];
    for (i, r) in rows.iter().enumerate() {
        for (j, o) in out.iter_mut().enumerate() {
            o.0[i] = r.0[j];
        }
    }
    out
}

/// `dst.copy_from_slice(src)` in whole vectors, the last one overlapping: ROI rows are 7 or 14
/// values, and a `memcpy` call per row cost more than the copy itself.
#[inline(always)]
fn copy_row(dst: &mut [f32], src: &[f32]) {
    let n = dst.len();
    assert_eq!(n, src.len(), "copy_row: lengths");
    if n < LANES {
        if n >= 4 {
            // The box head's rows of 7: two overlapping halves.
            let half = |v: &[f32]| -> [f32; 4] { [v[0], v[1], v[2], v[3]] };
            let (a, b) = (half(src), half(&src[n - 4..]));
            dst[..4].copy_from_slice(&a);
            dst[n - 4..].copy_from_slice(&b);
        } else {
            dst.iter_mut().zip(src).for_each(|(d, s)| *d = *s);
        }
        return;
    }
    for i in (0..n - LANES).step_by(LANES) {
        V8::load(&src[i..], LANES).store(&mut dst[i..], LANES);
    }
    V8::load(&src[n - LANES..], LANES).store(&mut dst[n - LANES..], LANES);
}

/// Y = Aᵀ M A + bias (+ ReLU) for the tiles of `rows`, written into `out` (N,O,OH,OW).
/// `m` is laid out [o][ξ·A+ν][tile] with rows of [`padded`]`(tiles)`.
#[inline(always)]
fn output_transform<const M: usize, const A: usize, T: Tile<M, A>>(
    geo: &Geometry,
    m: &[f32],
    rows: std::ops::Range<usize>,
    bias: Option<&[f32]>,
    relu: bool,
    out: &SharedOut,
) {
    let Conv3x3 { o, .. } = geo.s;
    let (th, tw, oh, ow) = (geo.th, geo.tw, geo.oh, geo.ow);
    let tb = rows.len() * tw;
    let tbp = padded(tb);
    let k = A * A;
    // Per tile: where its top-left output pixel is in output channel 0, and how many of its
    // M×M pixels' rows and columns lie inside the output.
    let tiles: Vec<(usize, usize, usize)> = rows
        .flat_map(|g| {
            let (img, i) = (g / th, g % th);
            (0..tw).map(move |j| ((img * o * oh + M * i) * ow + M * j, M.min(oh - M * i), M.min(ow - M * j)))
        })
        .collect();
    for oc in 0..o {
        let mo = &m[oc * k * tbp..][..k * tbp];
        let b = bias.map_or(0.0, |b| b[oc]);
        for t0 in (0..tb).step_by(LANES) {
            let lanes = LANES.min(tb - t0);
            // Along ξ for every ν (cols[ν][a]), then along ν (ys[a][b]). Loops, not
            // `array::from_fn`: its closures were not inlined, and outside this function they
            // lose its AVX2 code generation.
            let mut cols = [[V8::default(); M]; A];
            for (nu, col) in cols.iter_mut().enumerate() {
                let mut ms = [V8::default(); A];
                for (xi, mv) in ms.iter_mut().enumerate() {
                    *mv = V8::load(&mo[(xi * A + nu) * tbp + t0..], LANES);
                }
                *col = T::output(ms);
            }
            let mut ys = [[V8::default(); M]; M];
            for (a, yrow) in ys.iter_mut().enumerate() {
                let mut ss = [V8::default(); A];
                for (nu, sv) in ss.iter_mut().enumerate() {
                    *sv = cols[nu][a];
                }
                *yrow = T::output(ss);
            }
            for (l, &(base, nr, nc)) in tiles[t0..t0 + lanes].iter().enumerate() {
                for (a, yrow) in ys[..nr].iter().enumerate() {
                    // SAFETY: the output rows of a tile row belong to this block only, and
                    // within it to this tile's columns.
                    let dst = unsafe { out.slice(base + oc * oh * ow + a * ow, nc) };
                    for (d, yv) in dst.iter_mut().zip(yrow) {
                        let v = yv.0[l] + b;
                        *d = MaybeUninit::new(if relu { v.max(0.0) } else { v });
                    }
                }
            }
        }
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    /// Deterministic test values in −5 .. 5, no two neighbours alike.
    fn pattern(i: usize) -> f32 {
        (i * 7919 % 1013) as f32 / 101.0 - 5.0
    }

    /// The AVX2 input transform (AVX transposes, code compiled for AVX2) against the portable
    /// one: the same values bit for bit, padding columns included.
    fn input_paths_agree<const M: usize, const A: usize, T: Tile<M, A>>(s: Conv3x3) {
        let geo = Geometry::new::<M>(s);
        let (th, tw) = (geo.th, geo.tw);
        let x: Vec<f32> = (0..s.n * s.c * s.h * s.w).map(pattern).collect();
        let rows = 0..s.n * th;
        let len = s.c * A * A * padded(rows.len() * tw);
        let mut portable = vec![f32::NAN; len];
        input_transform::<M, A, T, false>(&geo, &x, rows.clone(), &mut portable);
        let mut simd = vec![f32::NAN; len];
        // SAFETY: the CPU has AVX2 and FMA (asserted).
        unsafe { input_transform_avx2::<M, A, T>(&geo, &x, rows, &mut simd) };
        let same = portable.iter().zip(&simd).all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "F({M}×{M}) {s:?}: the two input transforms differ");
    }

    /// The hand-factored `input` / `output` formulas compute Bᵀ d and Aᵀ m, and (Aᵀ, G, Bᵀ) is
    /// an F(M, 3) algorithm: Aᵀ((G g) ⊙ (Bᵀ d)) is the 1-D correlation of d with g.
    fn transforms_are_consistent<const M: usize, const A: usize, T: Tile<M, A>>() {
        let v8 = |f: &dyn Fn(usize) -> f32| -> [V8; A] { std::array::from_fn(|j| V8(std::array::from_fn(|l| f(j * LANES + l)))) };
        let d = v8(&pattern);
        let near = |a: f32, b: f32, what: &str| assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "F({M}×{M}) {what}: {a} vs {b}");
        for (x, y) in T::input(d).iter().zip(apply(&T::BT, d)) {
            (0..LANES).for_each(|l| near(x.0[l], y.0[l], "input formula vs Bᵀ"));
        }
        for (x, y) in T::output(d).iter().zip(apply(&T::AT, d)) {
            (0..LANES).for_each(|l| near(x.0[l], y.0[l], "output formula vs Aᵀ"));
        }
        let (dd, g) = (d.map(|v| v.0[0] as f64), [0.3f64, -1.7, 0.9]);
        let gd: Vec<f64> = (0..A).map(|j| (0..3).map(|k| T::G[j][k] as f64 * g[k]).sum()).collect();
        let bd: Vec<f64> = (0..A).map(|j| (0..A).map(|l| T::BT[j][l] as f64 * dd[l]).sum()).collect();
        for i in 0..M {
            let y: f64 = (0..A).map(|j| T::AT[i][j] as f64 * gd[j] * bd[j]).sum();
            let want: f64 = (0..3).map(|k| g[k] * dd[i + k]).sum();
            assert!((y - want).abs() <= 1e-5 * (1.0 + want.abs()), "F({M}×{M}) output {i}: {y} vs {want}");
        }
    }

    #[test]
    fn transform_formulas_match_their_matrices_and_convolve() {
        transforms_are_consistent::<2, 4, F2>();
        transforms_are_consistent::<4, 6, F4>();
        transforms_are_consistent::<5, 7, F5>();
    }

    #[test]
    fn simd_input_transform_is_the_portable_one() {
        assert!(has_avx2_fma(), "x86-64 test machines have AVX2 and FMA");
        // Mask-head, box-head and backbone-like shapes, with and without padding, rows shorter
        // than a vector and tile counts that are not multiples of eight.
        for (n, c, h, w, pad) in [(3, 5, 14, 14, 1), (4, 3, 7, 7, 1), (1, 2, 15, 22, 1), (2, 3, 9, 5, 0), (5, 1, 3, 4, 1)] {
            let s = Conv3x3 { n, c, h, w, o: 1, pad };
            input_paths_agree::<2, 4, F2>(s);
            input_paths_agree::<4, 6, F4>(s);
            input_paths_agree::<5, 7, F5>(s);
        }
    }
}
