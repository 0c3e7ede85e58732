//! numpy arrays inside detectron2 model-zoo `.pkl` files (`{"model": {name: ndarray}}`).

use super::element::ElementType;
use super::pickle::NdArray;
use super::CheckpointError;
use candle_core::Tensor;
use std::path::Path;

pub fn array_to_tensor(path: &Path, name: &str, a: &NdArray) -> Result<Tensor, CheckpointError> {
    let unsupported = |what: String| CheckpointError::UnsupportedDtype { path: path.to_path_buf(), tensor: name.to_string(), dtype: what };
    let el = ElementType::from_numpy(&a.descr).ok_or_else(|| unsupported(format!("numpy {}", a.descr)))?;
    let size = el.size();
    let numel = a.shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d)).filter(|&n| n.checked_mul(size).is_some());
    let Some(numel) = numel else {
        return Err(CheckpointError::Truncated { path: path.to_path_buf(), detail: format!("array `{name}` claims an impossible shape {:?}", a.shape) });
    };
    if a.data.len() != numel * size {
        return Err(CheckpointError::StorageTooSmall {
            path: path.to_path_buf(),
            tensor: name.to_string(),
            key: "numpy data".into(),
            available: a.data.len() / size,
            needed: numel,
            view: format!("numpy shape {:?}", a.shape),
        });
    }
    let mut data = a.data.clone();
    if a.byte_order == '>' && size > 1 {
        data.chunks_exact_mut(size).for_each(|c| c.reverse());
    }
    let tensor_err = |source: candle_core::Error| CheckpointError::Tensor { path: path.to_path_buf(), tensor: name.to_string(), cause: Box::new(source) };
    if a.fortran_order && a.shape.len() > 1 {
        // Fortran order = C order of the reversed shape, then transposed back.
        let rev: Vec<usize> = a.shape.iter().rev().copied().collect();
        let t = el.tensor(&data, &rev).map_err(tensor_err)?;
        let dims: Vec<usize> = (0..rev.len()).rev().collect();
        return t.permute(dims).and_then(|t| t.contiguous()).map_err(tensor_err);
    }
    el.tensor(&data, &a.shape).map_err(tensor_err)
}
