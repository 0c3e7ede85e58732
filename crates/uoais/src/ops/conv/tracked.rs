//! The convolution for training: native im2col + gemm forward and an exact backward
//! ([`native::backward`]) as one candle custom op, so autograd sees a single node per conv;
//! and the one place training-path values are summed in f64 ([`super::TrainingSums::F64`]).
//!
//! Why: the depth ResNet branch's weight gradients are sums with heavy cancellation
//! (Σ|g| / |Σg| ≈ 100 per stem channel; the normalised depth input is ≈ −42 nearly everywhere,
//! so the stem's gradient is ≈ −42 · Σg per channel). A few ReLU inputs in res_4 / res_5
//! sit within f32 accumulation noise of zero (|x| ≈ 3e-5 among activations of ≈ 30) and carry
//! large gradients: whichever side of zero a summation order puts them on moves the depth
//! gradients by up to 3e-2 (measured on tests/fixtures/train_rgbd). The official step decides
//! them as exact arithmetic does: with f32 sums our depth-branch gradient norms were 3.3e-2
//! (stem) and up to 9e-3 (res_2..res_4) off the reference, with f64 sums ≤ 6e-4.
//!
//! Only the forward values matter (an f64 backward under an f32 forward changes nothing), so
//! the gradient keeps flowing through the f32 evaluation: a full f64 graph makes the backward
//! ~1.7× slower.

use super::native;
use super::native::{im2col_shape, ConvShape};
use super::ConvSpec;
use crate::ops::contiguous_slice;
use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp2, CustomOp3, DType, Device, Layout, Result, Shape, Tensor};

/// `conv(x, weight) + bias` for f32 CPU tensors, groups 1. The bias is part of the op: as a
/// broadcast add, its gradient would be candle's slow reduction over (N, H, W). With `exact`,
/// the values are f64 sums rounded once (see the module docs for why the backbone needs them);
/// the backward is the same either way.
pub fn conv2d_tracked(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, spec: ConvSpec, exact: bool) -> Result<Tensor> {
    let (x, weight) = (x.contiguous()?, weight.contiguous()?);
    let op = TrackedConv { spec, exact };
    match bias {
        None => x.apply_op2(&weight, op),
        Some(b) => x.apply_op3(&weight, &b.contiguous()?, op),
    }
}

#[derive(Debug, Clone, Copy)]
struct TrackedConv {
    spec: ConvSpec,
    exact: bool,
}

impl TrackedConv {
    fn forward(&self, s: ConvShape, x: &[f32], w: &[f32], b: Option<&[f32]>) -> Result<Vec<f32>> {
        if !self.exact {
            return Ok(native::im2col_raw(s, x, w, b));
        }
        let dev = Device::Cpu;
        let f64_of = |v: &[f32], shape: &[usize]| Tensor::from_slice(v, shape, &dev)?.to_dtype(DType::F64);
        let y = f64_of(x, &[s.n, s.c, s.h, s.w])?.conv2d(
            &f64_of(w, &[s.o, s.c, s.kh, s.kw])?,
            self.spec.padding,
            self.spec.stride,
            self.spec.dilation,
            1,
        )?;
        // The bias is added after rounding, in f32, as the f32 path and [`accurate_value`] do: the
        // ReLU decisions the reference reproduces depend on that last rounding.
        let mut y = y.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
        if let Some(b) = b {
            for (k, plane) in y.chunks_mut((s.oh * s.ow).max(1)).enumerate() {
                let bk = b[k % s.o];
                plane.iter_mut().for_each(|v| *v += bk);
            }
        }
        Ok(y)
    }
}

fn f32_slice<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> Result<&'a [f32]> {
    match s {
        CpuStorage::F32(v) => contiguous_slice(v, l, l.shape().elem_count(), what),
        _ => candle_core::bail!("{what} must be f32, got {:?}", s.dtype()),
    }
}

impl CustomOp2 for TrackedConv {
    fn name(&self) -> &'static str {
        "conv2d_im2col"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let s = im2col_shape(l1.shape().dims4()?, l2.shape().dims4()?, self.spec)?;
        let y = self.forward(s, f32_slice(s1, l1, "conv input")?, f32_slice(s2, l2, "conv weight")?, None)?;
        Ok((CpuStorage::F32(y), Shape::from((s.n, s.o, s.oh, s.ow))))
    }

    fn bwd(&self, x: &Tensor, weight: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (gx, gw, _) = self.grads(x, weight, None, grad)?;
        Ok((gx, gw))
    }
}

impl CustomOp3 for TrackedConv {
    fn name(&self) -> &'static str {
        "conv2d_im2col_bias"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let s = im2col_shape(l1.shape().dims4()?, l2.shape().dims4()?, self.spec)?;
        let b = f32_slice(s3, l3, "conv bias")?;
        if b.len() != s.o {
            candle_core::bail!("conv: bias has {} values for {} output channels", b.len(), s.o);
        }
        let y = self.forward(s, f32_slice(s1, l1, "conv input")?, f32_slice(s2, l2, "conv weight")?, Some(b))?;
        Ok((CpuStorage::F32(y), Shape::from((s.n, s.o, s.oh, s.ow))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        weight: &Tensor,
        bias: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        self.grads(x, weight, Some(bias), grad)
    }
}

impl TrackedConv {
    /// Gradients w.r.t. the input, the weight and the bias (when given), each only if it is
    /// tracked.
    fn grads(
        &self,
        x: &Tensor,
        weight: &Tensor,
        bias: Option<&Tensor>,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let s = im2col_shape(x.dims4()?, weight.dims4()?, self.spec)?;
        let g = grad.contiguous()?;
        let tracked = |t: &Tensor| t.track_op() || t.is_variable();
        let (gx, gw) = native::with_data(x, |xd| {
            native::with_data(weight, |wd| {
                native::with_data(&g, |gd| native::backward::conv_backward(s, xd, wd, gd, tracked(x), tracked(weight)))
            })
        })???;
        let dev = x.device();
        let gx = gx.map(|v| Tensor::from_vec(v, x.shape(), dev)).transpose()?;
        let gw = gw.map(|v| Tensor::from_vec(v, weight.shape(), dev)).transpose()?;
        let gb = match bias {
            Some(b) if tracked(b) => {
                let sums = native::with_data(&g, |gd| native::backward::bias_backward(gd, s.o, s.oh * s.ow))?;
                Some(Tensor::from_vec(sums, b.shape(), dev)?)
            }
            _ => None,
        };
        Ok((gx, gw, gb))
    }
}

/// Off the CPU, where the custom op does not run: `conv(x, weight)` whose value is the f64
/// evaluation rounded to the input dtype and whose gradient is that of the evaluation in the
/// input dtype.
pub(super) fn accurate_value(
    x: &Tensor,
    weight: &Tensor,
    conv: impl Fn(&Tensor, &Tensor) -> Result<Tensor>,
) -> Result<Tensor> {
    let dtype = x.dtype();
    let y = conv(x, weight)?;
    if dtype == DType::F64 {
        return Ok(y);
    }
    let exact = conv(&x.detach().to_dtype(DType::F64)?, &weight.detach().to_dtype(DType::F64)?)?.to_dtype(dtype)?;
    // y + (exact − y): the value of `exact` (the difference of two nearby floats is exact, or
    // within an ulp of it near zero), the gradient of `y`.
    let correction = (exact - y.detach())?;
    y + correction
}
