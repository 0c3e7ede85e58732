//! Non-finite values: a checkpoint (or an input) holding NaN or ±inf runs without any error and
//! silently produces garbage, so it is refused up front.

use super::{CheckpointError, StateDict};
use candle_core::Tensor;

/// Number of NaN / ±inf elements of a float tensor (0 for integer tensors). `x − x` is 0 for
/// every finite x and NaN otherwise, which needs no overflow-prone reduction of the values.
pub fn count_non_finite(t: &Tensor) -> candle_core::Result<usize> {
    if !t.dtype().is_float() || t.elem_count() == 0 {
        return Ok(0);
    }
    let d = (t - t)?;
    let bad = d.ne(&d.zeros_like()?)?;
    Ok(bad.to_dtype(candle_core::DType::U32)?.sum_all()?.to_scalar::<u32>()? as usize)
}

/// Fails on the first tensor of `state` (in name order) that holds NaN or ±inf.
pub fn check_finite(state: &StateDict, checkpoint: &str) -> Result<(), CheckpointError> {
    for (name, t) in state {
        let count = count_non_finite(t).map_err(|e| CheckpointError::Build { checkpoint: checkpoint.to_string(), error: Box::new(e) })?;
        if count > 0 {
            return Err(CheckpointError::NonFinite { checkpoint: checkpoint.to_string(), tensor: name.clone(), count, numel: t.elem_count() });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn counts_nan_and_inf_only() {
        let t = Tensor::new(&[1.0f32, f32::NAN, f32::INFINITY, -f32::INFINITY, f32::MAX, 0.0], &Device::Cpu).unwrap();
        assert_eq!(count_non_finite(&t).unwrap(), 3);
        assert_eq!(count_non_finite(&Tensor::new(&[3i64, 4], &Device::Cpu).unwrap()).unwrap(), 0);
        let mut state = StateDict::new();
        state.insert("a.weight".into(), Tensor::ones(3, candle_core::DType::F32, &Device::Cpu).unwrap());
        assert!(check_finite(&state, "x.pth").is_ok());
        state.insert("b.bias".into(), t);
        let e = check_finite(&state, "x.pth").unwrap_err().to_string();
        assert!(e.contains("x.pth") && e.contains("b.bias") && e.contains("3 of 6"), "{e}");
    }
}
