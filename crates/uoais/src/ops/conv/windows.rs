//! Padding and strided sliding-window *views* of (N,C,H,W) tensors: the building blocks of the
//! conv lowerings, the stem max-pool and P6.

use candle_core::{Result, Tensor};

/// Output size of a convolution / pooling window along one axis.
pub fn out_size(input: usize, k: usize, stride: usize, padding: usize, dilation: usize) -> Result<usize> {
    let span = dilation * (k - 1) + 1;
    if input + 2 * padding < span {
        candle_core::bail!("conv2d: input size {input} (+2×{padding} padding) smaller than the kernel span {span}");
    }
    Ok((input + 2 * padding - span) / stride + 1)
}

/// Pads `x` (N,C,H,W) with `value` on each side: `(top, bottom, left, right)`.
pub fn pad_hw(x: &Tensor, top: usize, bottom: usize, left: usize, right: usize, value: f64) -> Result<Tensor> {
    if top + bottom + left + right == 0 {
        return Ok(x.clone());
    }
    if value == 0.0 {
        return x.pad_with_zeros(2, top, bottom)?.pad_with_zeros(3, left, right);
    }
    let (n, c, h, w) = x.dims4()?;
    let fill = |hh: usize, ww: usize| -> Result<Tensor> {
        Tensor::full(value as f32, (n, c, hh, ww), x.device())?.to_dtype(x.dtype())
    };
    let mut rows = Vec::with_capacity(3);
    if top > 0 {
        rows.push(fill(top, w)?);
    }
    rows.push(x.clone());
    if bottom > 0 {
        rows.push(fill(bottom, w)?);
    }
    let x = Tensor::cat(&rows, 2)?;
    let hp = h + top + bottom;
    let mut cols = Vec::with_capacity(3);
    if left > 0 {
        cols.push(fill(hp, left)?);
    }
    cols.push(x);
    if right > 0 {
        cols.push(fill(hp, right)?);
    }
    Tensor::cat(&cols, 3)
}

/// Sliding-window views over a padded (N,C,Hp,Wp) tensor: the view of kernel tap (dy, dx)
/// is `xp[.., dy + s·i, dx + s·j]` for i < out_h, j < out_w. Strided access is expressed by
/// splitting each axis into (Hp/s, s) phases, so every tap is a view (no copy).
pub struct Windows {
    phases: Tensor,
    stride: usize,
    out_h: usize,
    out_w: usize,
}

impl Windows {
    /// Pads `x` by `(top, left)` and enough at the bottom/right (with `value`) that every tap
    /// with offset < `max_offset` fits, then prepares the phase split.
    pub fn new(
        x: &Tensor,
        top_left: (usize, usize),
        max_offset: (usize, usize),
        stride: usize,
        out: (usize, usize),
        value: f64,
    ) -> Result<Self> {
        let (_, _, h, w) = x.dims4()?;
        let need = |offset: usize, n_out: usize| stride * (offset / stride + n_out);
        let round = |v: usize| v.div_ceil(stride) * stride;
        let hp = round((h + top_left.0).max(need(max_offset.0, out.0)));
        let wp = round((w + top_left.1).max(need(max_offset.1, out.1)));
        let xp = pad_hw(x, top_left.0, hp - h - top_left.0, top_left.1, wp - w - top_left.1, value)?;
        let phases = if stride == 1 {
            xp
        } else {
            let (n, c, _, _) = xp.dims4()?;
            xp.contiguous()?.reshape((n, c, hp / stride, stride, wp / stride, stride))?
        };
        Ok(Windows { phases, stride, out_h: out.0, out_w: out.1 })
    }

    /// The (N,C,out_h,out_w) view of the tap at offset (dy, dx) in the padded input.
    pub fn tap(&self, dy: usize, dx: usize) -> Result<Tensor> {
        let s = self.stride;
        if s == 1 {
            return self.phases.narrow(2, dy, self.out_h)?.narrow(3, dx, self.out_w);
        }
        self.phases
            .narrow(5, dx % s, 1)?
            .squeeze(5)?
            .narrow(3, dy % s, 1)?
            .squeeze(3)?
            .narrow(2, dy / s, self.out_h)?
            .narrow(3, dx / s, self.out_w)
    }
}

/// `x[.., ::step, ::step]` (detectron2's P6 `max_pool2d(kernel 1, stride 2)`), as a copy.
pub fn subsample(x: &Tensor, step: usize) -> Result<Tensor> {
    let (_, _, h, w) = x.dims4()?;
    let out = (h.div_ceil(step), w.div_ceil(step));
    Windows::new(x, (0, 0), (0, 0), step, out, 0.0)?.tap(0, 0)?.contiguous()
}
