//! Winograd F(2×2, 3×3) for 3×3 / stride 1 / dilation 1 convolutions (Lavin & Gray 2015):
//! each 2×2 output tile costs 16 multiplies per channel pair instead of 36, so the gemm work of
//! these convs (half of the backbone's FLOPs) drops 2.25×. The transforms only add, subtract and
//! halve, so the result stays within a few ulp-scale relative error of direct convolution.
//!
//! Y = Aᵀ [ (G g Gᵀ) ⊙ (Bᵀ d B) ] A per tile, the channel sum of ⊙ done as 16 matmuls.
//! Built from candle ops only (views, add/sub, matmul), so it is differentiable.

use candle_core::{Result, Tensor, D};

use super::super::windows::{out_size, Windows};

/// G (4×3): the filter transform.
const G: [[f32; 3]; 4] = [[1.0, 0.0, 0.0], [0.5, 0.5, 0.5], [0.5, -0.5, 0.5], [0.0, 0.0, 1.0]];

/// Bᵀ d B along one axis of a 4-tap input: [d0 − d2, d1 + d2, d2 − d1, d1 − d3].
fn input_1d(d: &[Tensor; 4]) -> Result<[Tensor; 4]> {
    Ok([(&d[0] - &d[2])?, (&d[1] + &d[2])?, (&d[2] - &d[1])?, (&d[1] - &d[3])?])
}

/// Aᵀ m along one axis: [m0 + m1 + m2, m1 − m2 − m3].
fn output_1d(m: &[Tensor; 4]) -> Result<[Tensor; 2]> {
    Ok([((&m[0] + &m[1])? + &m[2])?, ((&m[1] - &m[2])? - &m[3])?])
}

/// U = G g Gᵀ for every (out, in) pair: (16, O, C), row-major over the 4×4 tile.
fn filter_transform(weight: &Tensor) -> Result<Tensor> {
    let (o, c, _, _) = weight.dims4()?;
    // kron(G, G): (16, 9) with [(ξ,ν), (y,x)] = G[ξ][y]·G[ν][x].
    let mut k = Vec::with_capacity(16 * 9);
    for gx in G {
        for gn in G {
            for a in gx {
                for b in gn {
                    k.push(a * b);
                }
            }
        }
    }
    let kron = Tensor::from_vec(k, (16, 9), weight.device())?.to_dtype(weight.dtype())?;
    // (16, 9) · (9, O·C) → (16, O·C).
    kron.matmul(&weight.reshape((o * c, 9))?.t()?)?.reshape((16, o, c))
}

pub(super) fn winograd_3x3(x: &Tensor, weight: &Tensor, padding: usize) -> Result<Tensor> {
    let (n, c, h, w) = x.dims4()?;
    let (o, _, _, _) = weight.dims4()?;
    let (oh, ow) = (out_size(h, 3, 1, padding, 1)?, out_size(w, 3, 1, padding, 1)?);
    let (th, tw) = (oh.div_ceil(2), ow.div_ceil(2));
    let x = if n == 1 { x.clone() } else { x.transpose(0, 1)? }; // (C,N,H,W)
                                                                 // Tile (i, j) reads padded rows 2i..2i+3, cols 2j..2j+3: taps of a stride-2 window.
    let win = Windows::new(&x, (padding, padding), (3, 3), 2, (th, tw), 0.0)?;
    let taps =
        |dy: usize| -> Result<[Tensor; 4]> { Ok([win.tap(dy, 0)?, win.tap(dy, 1)?, win.tap(dy, 2)?, win.tap(dy, 3)?]) };
    // Along x for each input row, then along y: v[ν][ξ] = (Bᵀ d B)[ξ][ν].
    let rows = [input_1d(&taps(0)?)?, input_1d(&taps(1)?)?, input_1d(&taps(2)?)?, input_1d(&taps(3)?)?];
    let column = |nu: usize| [rows[0][nu].clone(), rows[1][nu].clone(), rows[2][nu].clone(), rows[3][nu].clone()];
    let v = [input_1d(&column(0))?, input_1d(&column(1))?, input_1d(&column(2))?, input_1d(&column(3))?];
    // ξ-major order (row ξ, column ν), matching the filter transform.
    let vs = (0..16).map(|i| v[i % 4][i / 4].unsqueeze(0)).collect::<Result<Vec<_>>>()?;
    let t = n * th * tw;
    let vmat = Tensor::cat(&vs, 0)?.reshape((16, c, t))?;
    let m = filter_transform(weight)?.matmul(&vmat)?; // (16, O, T)
    let mt = |i: usize| -> Result<Tensor> { m.get(i) };
    // Aᵀ along ξ for each ν (s[ν][a]), then along ν.
    let s =
        (0..4).map(|nu| output_1d(&[mt(nu)?, mt(4 + nu)?, mt(8 + nu)?, mt(12 + nu)?])).collect::<Result<Vec<_>>>()?;
    let row = |a: usize| [s[0][a].clone(), s[1][a].clone(), s[2][a].clone(), s[3][a].clone()];
    let ([y00, y01], [y10, y11]) = (output_1d(&row(0))?, output_1d(&row(1))?);
    let y = [y00, y01, y10, y11];
    // y[2a+b] is output pixel (2i+a, 2j+b) of every tile: interleave to (O, N, 2th, 2tw).
    let y = Tensor::stack(&y, 0)?.reshape((2, 2, o, n, th, tw))?;
    let y = y.permute((2, 3, 4, 0, 5, 1))?.contiguous()?.reshape((o, n, 2 * th, 2 * tw))?;
    let y = if 2 * th != oh || 2 * tw != ow { y.narrow(2, 0, oh)?.narrow(D::Minus1, 0, ow)? } else { y };
    if n == 1 {
        y.reshape((1, o, oh, ow))
    } else {
        y.transpose(0, 1)?.contiguous()
    }
}
