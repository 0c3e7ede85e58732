//! Whole-image im2col from strided views (one bulk copy by `Tensor::cat`) + one matmul.

use candle_core::{Result, Tensor};

use super::super::windows::{out_size, Windows};

pub(super) fn im2col_matmul(
    x: &Tensor,
    weight: &Tensor,
    stride: usize,
    padding: usize,
    dilation: usize,
) -> Result<Tensor> {
    let (n, c, h, w) = x.dims4()?;
    let (o, ci, kh, kw) = weight.dims4()?;
    if ci != c {
        candle_core::bail!("conv2d: input has {c} channels, weight {:?} expects {ci}", weight.dims());
    }
    let oh = out_size(h, kh, stride, padding, dilation)?;
    let ow = out_size(w, kw, stride, padding, dilation)?;
    let x = if n == 1 { x.clone() } else { x.transpose(0, 1)? }; // (C,N,H,W)-ordered taps
    let cols = if kh == 1 && kw == 1 && padding == 0 {
        if stride == 1 {
            x.clone()
        } else {
            Windows::new(&x, (0, 0), (0, 0), stride, (oh, ow), 0.0)?.tap(0, 0)?
        }
    } else {
        // Rows ordered (ky, kx, c): the weight is permuted to match (cheap: weights are small).
        let win =
            Windows::new(&x, (padding, padding), (dilation * (kh - 1), dilation * (kw - 1)), stride, (oh, ow), 0.0)?;
        let mut taps = Vec::with_capacity(kh * kw);
        for ky in 0..kh {
            for kx in 0..kw {
                taps.push(win.tap(ky * dilation, kx * dilation)?);
            }
        }
        Tensor::cat(&taps, 0)?
    };
    let cols = cols.contiguous()?.reshape((kh * kw * c, n * oh * ow))?;
    let wmat = if kh == 1 && kw == 1 {
        weight.reshape((o, c))?
    } else {
        weight.permute((0, 2, 3, 1))?.contiguous()?.reshape((o, kh * kw * c))?
    };
    let y = wmat.matmul(&cols)?.reshape((o, n, oh, ow))?;
    if n == 1 {
        y.reshape((1, o, oh, ow))
    } else {
        y.transpose(0, 1)?.contiguous()
    }
}
