//! `.safetensors` reading (with the same f32 conversion as `.pth`) and atomic writing.

use super::element::ElementType;
use super::{CheckpointError, StateDict};
use candle_core::{DType, Tensor};
use std::collections::HashMap;
use std::path::Path;

pub fn read(path: &Path, bytes: &[u8]) -> Result<StateDict, CheckpointError> {
    let bad = |detail: String| CheckpointError::BadSafetensors { path: path.to_path_buf(), detail };
    let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| bad(e.to_string()))?;
    let mut out = StateDict::new();
    for (name, view) in st.tensors() {
        let el = ElementType::from_safetensors(view.dtype()).ok_or_else(|| CheckpointError::UnsupportedDtype {
            path: path.to_path_buf(),
            tensor: name.clone(),
            dtype: format!("safetensors {:?}", view.dtype()),
        })?;
        let t = el
            .tensor(view.data(), view.shape())
            .map_err(|source| CheckpointError::Tensor { path: path.to_path_buf(), tensor: name.clone(), cause: Box::new(source) })?;
        out.insert(name, t);
    }
    Ok(out)
}

/// A tensor's bytes in the form `safetensors::serialize` wants.
struct Raw {
    dtype: safetensors::Dtype,
    shape: Vec<usize>,
    data: Vec<u8>,
}

impl safetensors::View for &Raw {
    fn dtype(&self) -> safetensors::Dtype {
        self.dtype
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> std::borrow::Cow<'_, [u8]> {
        std::borrow::Cow::Borrowed(&self.data)
    }
    fn data_len(&self) -> usize {
        self.data.len()
    }
}

/// Floats are written as f32 (the loader's own convention), integers in their own type.
fn raw(t: &Tensor) -> candle_core::Result<Raw> {
    use safetensors::Dtype as D;
    let t = t.to_device(&candle_core::Device::Cpu)?.flatten_all()?;
    let (dtype, data): (D, Vec<u8>) = match t.dtype() {
        DType::I64 => (D::I64, t.to_vec1::<i64>()?.iter().flat_map(|v| v.to_le_bytes()).collect()),
        DType::I32 => (D::I32, t.to_vec1::<i32>()?.iter().flat_map(|v| v.to_le_bytes()).collect()),
        DType::I16 => (D::I16, t.to_vec1::<i16>()?.iter().flat_map(|v| v.to_le_bytes()).collect()),
        DType::U32 => (D::U32, t.to_vec1::<u32>()?.iter().flat_map(|v| v.to_le_bytes()).collect()),
        DType::U8 => (D::U8, t.to_vec1::<u8>()?),
        _ => (D::F32, t.to_dtype(DType::F32)?.to_vec1::<f32>()?.iter().flat_map(|v| v.to_le_bytes()).collect()),
    };
    Ok(Raw { dtype, shape: Vec::new(), data })
}

/// Serialises a state dict (plus string metadata) to safetensors bytes.
pub fn to_bytes(path: &Path, state: &StateDict, metadata: HashMap<String, String>) -> Result<Vec<u8>, CheckpointError> {
    let mut raws = Vec::with_capacity(state.len());
    for (name, t) in state {
        let mut r = raw(t).map_err(|source| CheckpointError::Tensor { path: path.to_path_buf(), tensor: name.clone(), cause: Box::new(source) })?;
        r.shape = t.dims().to_vec();
        raws.push((name.as_str(), r));
    }
    let views = raws.iter().map(|(n, r)| (*n, r));
    let meta = if metadata.is_empty() { None } else { Some(metadata) };
    safetensors::serialize(views, meta).map_err(|e| CheckpointError::Write { path: path.to_path_buf(), detail: e.to_string() })
}

/// Writes a state dict as `.safetensors`, atomically (readers never see a partial file).
pub fn write(path: &Path, state: &StateDict, metadata: HashMap<String, String>) -> Result<(), CheckpointError> {
    let bytes = to_bytes(path, state, metadata)?;
    crate::util::atomic::write_atomic(path, &bytes)
        .map_err(|e| CheckpointError::Write { path: path.to_path_buf(), detail: format!("{e:#}") })
}
