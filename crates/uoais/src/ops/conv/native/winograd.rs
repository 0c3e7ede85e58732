//! Winograd F(m×m, 3×3) convolution (Lavin & Gray 2015) on raw f32 slices, for inference.
//!
//! Per block of tile rows: input transform V = Bᵀ d B of every α×α input tile (α = m + 2),
//! α² gemms M_k = U_k · V_k over the channels (U = G g Gᵀ, the filter transform), output
//! transform Y = Aᵀ M A with bias and ReLU, written straight into the output. A tile costs α²
//! multiplies per channel pair instead of 9m²: F(2×2) 16 for 4 outputs, F(4×4) 36 for 16.
//! The transforms are written out as formulas on [`V8`] (eight tiles at a time) and compiled for
//! AVX2 + FMA where the CPU has them.

use super::blocks::{for_each_block, split, write_act, SharedOut};
use super::gemm::{sgemm, MatRef};
use super::lanes::{has_avx2_fma, LANES, V8};
use super::scratch::with_buffers;
use rayon::prelude::*;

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

/// F(4×4, 3×3), interpolation points 0, ±1, ±2, ∞: ~10× the rounding error of direct
/// convolution (~1e-5 of the output's magnitude at 768 channels) for 2.25 multiplies per output.
pub struct F4;

impl Tile<4, 6> for F4 {
    const BT: [[f32; 6]; 6] = [
        [4.0, 0.0, -5.0, 0.0, 1.0, 0.0],
        [0.0, -4.0, -4.0, 1.0, 1.0, 0.0],
        [0.0, 4.0, -4.0, -1.0, 1.0, 0.0],
        [0.0, -2.0, -1.0, 2.0, 1.0, 0.0],
        [0.0, 2.0, -1.0, -2.0, 1.0, 0.0],
        [0.0, 4.0, 0.0, -5.0, 0.0, 1.0],
    ];
    const G: [[f32; 3]; 6] = [
        [1.0 / 4.0, 0.0, 0.0],
        [-1.0 / 6.0, -1.0 / 6.0, -1.0 / 6.0],
        [-1.0 / 6.0, 1.0 / 6.0, -1.0 / 6.0],
        [1.0 / 24.0, 1.0 / 12.0, 1.0 / 6.0],
        [1.0 / 24.0, -1.0 / 12.0, 1.0 / 6.0],
        [0.0, 0.0, 1.0],
    ];
    const AT: [[f32; 6]; 4] = [
        [1.0, 1.0, 1.0, 1.0, 1.0, 0.0],
        [0.0, 1.0, -1.0, 2.0, -2.0, 0.0],
        [0.0, 1.0, 1.0, 4.0, 4.0, 0.0],
        [0.0, 1.0, -1.0, 8.0, -8.0, 1.0],
    ];

    // BT and AT with their common subexpressions shared.
    #[inline(always)]
    fn input([d0, d1, d2, d3, d4, d5]: [V8; 6]) -> [V8; 6] {
        let (a, b) = (d4 - d2 * 4.0, d3 - d1 * 4.0);
        let (c, e) = (d4 - d2, (d3 - d1) * 2.0);
        [d0 * 4.0 - d2 * 5.0 + d4, a + b, a - b, c + e, c - e, d1 * 4.0 - d3 * 5.0 + d5]
    }

    #[inline(always)]
    fn output([m0, m1, m2, m3, m4, m5]: [V8; 6]) -> [V8; 4] {
        let (p12, n12) = (m1 + m2, m1 - m2);
        let (p34, n34) = (m3 + m4, m3 - m4);
        [m0 + p12 + p34, n12 + n34 * 2.0, p12 + p34 * 4.0, n12 + n34 * 8.0 + m5]
    }
}

/// F(5×5, 3×3), points 0, ±1, ±½, −2, ∞ (Toom–Cook construction): rounding error like F(4×4)
/// in our tests, 1.96 multiplies per output; 14×14 (the mask heads) is 3×3 tiles with little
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

/// Multiplies per output pixel and channel pair with tile size `m` (padding waste included).
pub fn cost(s: &Conv3x3, m: usize) -> f64 {
    let (oh, ow) = s.out_hw();
    let a = (m + 2) as f64;
    (oh.div_ceil(m) * ow.div_ceil(m)) as f64 * a * a / (oh * ow) as f64
}

/// Where tiles are: tile rows g = (image, i) of `tw` tiles each.
struct Geometry {
    s: Conv3x3,
    th: usize,
    tw: usize,
    oh: usize,
    ow: usize,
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
    let (oh, ow) = s.out_hw();
    let (th, tw) = (oh.div_ceil(M), ow.div_ceil(M));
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
    let geo = Geometry { s, th, tw, oh, ow };
    let avx2 = has_avx2_fma();
    for_each_block(&blocks, |rows| {
        let tb = rows.len() * tw;
        with_buffers(c * k * tb, o * k * tb, |v, m| {
            if avx2 {
                // SAFETY: the CPU has AVX2 and FMA.
                unsafe { input_transform_avx2::<M, A, T>(&geo, x, rows.clone(), v) }
            } else {
                input_transform::<M, A, T>(&geo, x, rows.clone(), v)
            }
            for kk in 0..k {
                let uk = MatRef::new(&u[kk * c..], o, c, k * c);
                let vk = MatRef::new(&v[kk * tb..], c, tb, k * tb);
                sgemm(uk, vk, &mut m[kk * tb..], k * tb);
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
    let mut u = vec![0f32; o * k * c];
    let avx2 = has_avx2_fma();
    u.par_chunks_mut(k * c).enumerate().for_each(|(oc, uo)| {
        let w = &weight[oc * c * 9..][..c * 9];
        if avx2 {
            // SAFETY: the CPU has AVX2 and FMA.
            unsafe { filter_transform_avx2::<M, A, T>(w, c, uo) }
        } else {
            filter_transform_one::<M, A, T>(w, c, uo)
        }
    });
    u
}

#[target_feature(enable = "avx2,fma")]
unsafe fn filter_transform_avx2<const M: usize, const A: usize, T: Tile<M, A>>(w: &[f32], c: usize, uo: &mut [f32]) {
    filter_transform_one::<M, A, T>(w, c, uo)
}

/// G g Gᵀ for the C filters of one output channel (`w`: C×9), eight channels at a time.
#[inline(always)]
fn filter_transform_one<const M: usize, const A: usize, T: Tile<M, A>>(w: &[f32], c: usize, uo: &mut [f32]) {
    for c0 in (0..c).step_by(LANES) {
        let lanes = LANES.min(c - c0);
        let mut g = [V8::default(); 9];
        for l in 0..lanes {
            for (i, gv) in g.iter_mut().enumerate() {
                gv.0[l] = w[(c0 + l) * 9 + i];
            }
        }
        // t = G g (A×3), then t Gᵀ (A×A).
        let t: [[V8; 3]; A] = std::array::from_fn(|xi| {
            std::array::from_fn(|x| g[x] * T::G[xi][0] + g[3 + x] * T::G[xi][1] + g[6 + x] * T::G[xi][2])
        });
        for (xi, row) in t.iter().enumerate() {
            for nu in 0..A {
                let v = row[0] * T::G[nu][0] + row[1] * T::G[nu][1] + row[2] * T::G[nu][2];
                v.store(&mut uo[(xi * A + nu) * c + c0..], lanes);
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
    input_transform::<M, A, T>(geo, x, rows, v)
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

/// V for the tiles of tile rows `rows`, laid out [c][ξ·A+ν][tile], tiles numbered row-major
/// within the block; eight consecutive tiles (across tile rows) are transformed together.
#[inline(always)]
fn input_transform<const M: usize, const A: usize, T: Tile<M, A>>(
    geo: &Geometry,
    x: &[f32],
    rows: std::ops::Range<usize>,
    v: &mut [f32],
) {
    let Conv3x3 { c, h, w, pad, .. } = geo.s;
    let (th, tw) = (geo.th, geo.tw);
    let nrows = rows.len();
    let tb = nrows * tw;
    let k = A * A;
    // Per tile row, its A input rows zero-padded to columns −pad .. M·tw + 2 − pad.
    let wp = M * tw + 2;
    let strip_len = A * wp;
    let mut strips = vec![0f32; nrows * strip_len];
    // Offset of each tile's top-left tap in `strips`.
    let base: Vec<usize> = (0..tb).map(|t| (t / tw) * strip_len + M * (t % tw)).collect();
    for ci in 0..c {
        for (r, g) in rows.clone().enumerate() {
            let (img, i) = (g / th, g % th);
            let plane = &x[(img * c + ci) * h * w..][..h * w];
            for y in 0..A {
                let dst = &mut strips[r * strip_len + y * wp..][..wp];
                let iy = (M * i + y) as isize - pad as isize;
                if iy < 0 || iy >= h as isize {
                    dst.fill(0.0);
                } else {
                    dst[..pad].fill(0.0);
                    dst[pad..pad + w].copy_from_slice(&plane[iy as usize * w..][..w]);
                    dst[pad + w..].fill(0.0);
                }
            }
        }
        let vc = &mut v[ci * k * tb..][..k * tb];
        for t0 in (0..tb).step_by(LANES) {
            let lanes = LANES.min(tb - t0);
            let mut d = [[V8::default(); A]; A];
            for (l, &b) in base[t0..t0 + lanes].iter().enumerate() {
                for (y, dy) in d.iter_mut().enumerate() {
                    let src = &strips[b + y * wp..][..A];
                    for (xx, dv) in dy.iter_mut().enumerate() {
                        dv.0[l] = src[xx];
                    }
                }
            }
            // Along y for every column x, then along x: V[ξ][ν].
            let mut t = [[V8::default(); A]; A]; // t[ξ][x]
            for xx in 0..A {
                let col = T::input(std::array::from_fn(|y| d[y][xx]));
                for xi in 0..A {
                    t[xi][xx] = col[xi];
                }
            }
            for (xi, trow) in t.iter().enumerate() {
                let vrow = T::input(*trow);
                for (nu, vv) in vrow.iter().enumerate() {
                    vv.store(&mut vc[(xi * A + nu) * tb + t0..], lanes);
                }
            }
        }
    }
}

/// Y = Aᵀ M A + bias (+ ReLU) for the tiles of `rows`, written into `out` (N,O,OH,OW).
/// `m` is laid out [o][ξ·A+ν][tile].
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
    let nrows = rows.len();
    let tb = nrows * tw;
    let k = A * A;
    // Per tile row, its M output rows of M·tw columns.
    let yw = M * tw;
    let strip_len = M * yw;
    let mut ybuf = vec![0f32; nrows * strip_len];
    let base: Vec<usize> = (0..tb).map(|t| (t / tw) * strip_len + M * (t % tw)).collect();
    for oc in 0..o {
        let mo = &m[oc * k * tb..][..k * tb];
        for t0 in (0..tb).step_by(LANES) {
            let lanes = LANES.min(tb - t0);
            let load = |kk: usize| V8::load(&mo[kk * tb + t0..], lanes);
            // Along ξ for every ν (s[a][ν]), then along ν.
            let mut s = [[V8::default(); A]; M];
            for nu in 0..A {
                let col = T::output(std::array::from_fn(|xi| load(xi * A + nu)));
                for (srow, v) in s.iter_mut().zip(col) {
                    srow[nu] = v;
                }
            }
            for (a, srow) in s.iter().enumerate() {
                let yrow = T::output(*srow);
                for (l, &b) in base[t0..t0 + lanes].iter().enumerate() {
                    for (bb, yv) in yrow.iter().enumerate() {
                        ybuf[b + a * yw + bb] = yv.0[l];
                    }
                }
            }
        }
        let b = bias.map_or(0.0, |b| b[oc]);
        for (r, g) in rows.clone().enumerate() {
            let (img, i) = (g / th, g % th);
            for a in 0..M.min(oh - M * i) {
                let row = M * i + a;
                // SAFETY: output rows M·i .. M·i + M of image `img` belong to tile row g, which
                // only this block computes.
                let dst = unsafe { out.slice(((img * o + oc) * oh + row) * ow, ow) };
                write_act(dst, &ybuf[r * strip_len + a * yw..], b, relu);
            }
        }
    }
}
