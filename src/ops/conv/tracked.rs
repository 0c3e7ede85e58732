//! The convolution for training: native im2col + gemm forward and an exact backward
//! ([`native::backward`]) as one candle custom op, so autograd sees a single node per conv.

use super::native;
use super::native::im2col_shape;
use super::ConvSpec;
use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};

/// `conv(x, weight)` (no bias: added by the caller with a broadcast, whose gradient candle
/// handles) for f32 CPU tensors, groups 1.
pub fn conv2d_tracked(x: &Tensor, weight: &Tensor, spec: ConvSpec) -> Result<Tensor> {
    let op = TrackedConv { spec };
    x.contiguous()?.apply_op2(&weight.contiguous()?, op)
}

#[derive(Debug, Clone, Copy)]
struct TrackedConv {
    spec: ConvSpec,
}

fn f32_slice<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> Result<&'a [f32]> {
    match (s, l.contiguous_offsets()) {
        (CpuStorage::F32(v), Some((a, b))) => Ok(&v[a..b]),
        (CpuStorage::F32(_), None) => candle_core::bail!("conv: {what} must be contiguous"),
        _ => candle_core::bail!("conv: {what} must be f32, got {:?}", s.dtype()),
    }
}

impl CustomOp2 for TrackedConv {
    fn name(&self) -> &'static str {
        "conv2d_im2col"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let s = im2col_shape(l1.shape().dims4()?, l2.shape().dims4()?, self.spec)?;
        let x = f32_slice(s1, l1, "input")?;
        let w = f32_slice(s2, l2, "weight")?;
        let y = native::im2col_raw(s, x, w);
        Ok((CpuStorage::F32(y), Shape::from((s.n, s.o, s.oh, s.ow))))
    }

    fn bwd(&self, x: &Tensor, weight: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let s = im2col_shape(x.dims4()?, weight.dims4()?, self.spec)?;
        let g = grad.contiguous()?;
        let (want_x, want_w) = (x.track_op() || x.is_variable(), weight.track_op() || weight.is_variable());
        let (gx, gw) = native::with_f32(x, |xd| {
            native::with_f32(weight, |wd| {
                native::with_f32(&g, |gd| native::backward::conv_backward(s, xd, wd, gd, want_x, want_w))
            })
        })???;
        let dev = x.device();
        let gx = gx.map(|v| Tensor::from_vec(v, x.shape(), dev)).transpose()?;
        let gw = gw.map(|v| Tensor::from_vec(v, weight.shape(), dev)).transpose()?;
        Ok((gx, gw))
    }
}
