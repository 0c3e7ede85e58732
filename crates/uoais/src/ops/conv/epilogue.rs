//! What follows a conv's matmul: per-channel bias, ReLU, and the residual add + ReLU of a
//! bottleneck block.
//!
//! On the inference path (nothing tracks gradients) these run in place on the conv's fresh
//! output, in one parallel pass and without new buffers; candle's ops would make one pass and
//! one allocation each. When gradients are tracked they are ordinary candle ops.

use candle_core::{CpuStorage, InplaceOp2, Layout, Result, Tensor};
use rayon::prelude::*;

/// Below this many elements the parallel split is not worth it.
const PAR_MIN: usize = 1 << 15;

fn f32_slice<'a>(s: &'a CpuStorage, l: &Layout, len: usize) -> Option<&'a [f32]> {
    match s {
        CpuStorage::F32(v) if l.is_contiguous() => v.get(l.start_offset()..l.start_offset() + len),
        _ => None,
    }
}

/// y[n, c, ..] = act(y[n, c, ..] + bias[c]) for contiguous (N, C, H, W) f32.
struct BiasAct {
    relu: bool,
}

impl InplaceOp2 for BiasAct {
    fn name(&self) -> &'static str {
        "conv-bias-act"
    }

    fn cpu_fwd(&self, s1: &mut CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<()> {
        let (_, c, h, w) = l1.shape().dims4()?;
        let plane = h * w;
        let len = l1.shape().elem_count();
        let bias =
            f32_slice(s2, l2, c).ok_or_else(|| candle_core::Error::Msg("conv bias: not contiguous f32".into()))?;
        let start = l1.start_offset();
        let y = match s1 {
            CpuStorage::F32(v) if l1.is_contiguous() && plane > 0 => &mut v[start..start + len],
            _ => candle_core::bail!("conv bias: output not contiguous f32"),
        };
        let relu = self.relu;
        let apply = |(i, p): (usize, &mut [f32])| {
            let b = bias[i % c];
            if relu {
                p.iter_mut().for_each(|v| *v = (*v + b).max(0.0));
            } else {
                p.iter_mut().for_each(|v| *v += b);
            }
        };
        if len >= PAR_MIN {
            y.par_chunks_mut(plane).enumerate().for_each(apply);
        } else {
            y.chunks_mut(plane).enumerate().for_each(apply);
        }
        Ok(())
    }
}

/// y = relu(y + r) elementwise, same shape, both contiguous f32.
struct AddRelu;

impl InplaceOp2 for AddRelu {
    fn name(&self) -> &'static str {
        "residual-add-relu"
    }

    fn cpu_fwd(&self, s1: &mut CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<()> {
        let len = l1.shape().elem_count();
        let r = f32_slice(s2, l2, len).ok_or_else(|| candle_core::Error::Msg("residual: not contiguous f32".into()))?;
        let start = l1.start_offset();
        let y = match s1 {
            CpuStorage::F32(v) if l1.is_contiguous() => &mut v[start..start + len],
            _ => candle_core::bail!("residual: output not contiguous f32"),
        };
        const CHUNK: usize = 1 << 14;
        let apply = |(y, r): (&mut [f32], &[f32])| y.iter_mut().zip(r).for_each(|(a, b)| *a = (*a + b).max(0.0));
        if len >= PAR_MIN {
            y.par_chunks_mut(CHUNK).zip(r.par_chunks(CHUNK)).for_each(apply);
        } else {
            apply((y, r));
        }
        Ok(())
    }
}

fn in_place_ok(y: &Tensor, other: &Tensor) -> bool {
    y.device().is_cpu()
        && y.dtype() == candle_core::DType::F32
        && other.dtype() == candle_core::DType::F32
        && y.is_contiguous()
        && other.is_contiguous()
        && !y.track_op()
        && !other.track_op()
}

/// `act(y + bias[c])` for a conv output `y` that nothing else holds (it may be updated in place).
pub(super) fn bias_act(y: Tensor, bias: Option<&Tensor>, relu: bool) -> Result<Tensor> {
    let Some(b) = bias else {
        return if relu { y.relu() } else { Ok(y) };
    };
    if y.rank() == 4 && in_place_ok(&y, b) && b.elem_count() == y.dim(1)? {
        y.inplace_op2(b, &BiasAct { relu })?;
        return Ok(y);
    }
    let y = y.broadcast_add(&b.reshape((1, b.elem_count(), 1, 1))?)?;
    if relu {
        y.relu()
    } else {
        Ok(y)
    }
}

/// `relu(y + residual)` where `y` is a fresh conv output that nothing else holds.
pub fn residual_relu(y: Tensor, residual: &Tensor) -> Result<Tensor> {
    if y.dims() == residual.dims() && in_place_ok(&y, residual) {
        y.inplace_op2(residual, &AddRelu)?;
        return Ok(y);
    }
    (y + residual)?.relu()
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn reference(y: &Tensor, b: &Tensor, relu: bool) -> Result<Tensor> {
        let z = y.broadcast_add(&b.reshape((1, b.elem_count(), 1, 1))?)?;
        if relu {
            z.relu()
        } else {
            Ok(z)
        }
    }

    #[test]
    fn in_place_epilogues_equal_candle_ops() -> Result<()> {
        let dev = Device::Cpu;
        // Small and large (parallel) sizes.
        for (c, h, w) in [(3, 4, 5), (16, 48, 64)] {
            let y = Tensor::randn(0f32, 1., (1, c, h, w), &dev)?;
            let b = Tensor::randn(0f32, 1., c, &dev)?;
            for relu in [false, true] {
                let want = reference(&y, &b, relu)?;
                let got = bias_act(y.copy()?, Some(&b), relu)?;
                assert_eq!((got - want)?.abs()?.sum_all()?.to_scalar::<f32>()?, 0.0);
            }
            let r = Tensor::randn(0f32, 1., (1, c, h, w), &dev)?;
            let want = (&y + &r)?.relu()?;
            let got = residual_relu(y.copy()?, &r)?;
            assert_eq!((got - want)?.abs()?.sum_all()?.to_scalar::<f32>()?, 0.0);
        }
        Ok(())
    }

    #[test]
    fn tracked_tensors_are_not_modified_in_place_and_get_gradients() -> Result<()> {
        let dev = Device::Cpu;
        let y = Var::randn(0f32, 1., (1, 2, 3, 3), &dev)?;
        let b = Var::randn(0f32, 1., 2, &dev)?;
        let before = y.as_tensor().copy()?;
        let out = bias_act(y.as_tensor().clone(), Some(b.as_tensor()), true)?;
        let out = residual_relu(out, y.as_tensor())?;
        assert_eq!((y.as_tensor() - &before)?.abs()?.sum_all()?.to_scalar::<f32>()?, 0.0);
        let grads = out.sum_all()?.backward()?;
        assert!(grads.get(y.as_tensor()).is_some() && grads.get(b.as_tensor()).is_some());
        Ok(())
    }
}
