//! Picks the model's state dict out of a checkpoint's top-level value and materialises it.

use super::numpy_array::array_to_tensor;
use super::pickle::Value;
use super::torch_file::Storages;
use super::{CheckpointError, StateDict};
use std::path::Path;

/// The state dict under `key` (detectron2: `model`), or the whole value if it is itself a
/// state dict (a bare `torch.save(model.state_dict())`).
pub fn select<'v>(path: &Path, top: &'v Value, key: &str) -> Result<&'v Value, CheckpointError> {
    if let Some(v) = top.get(key) {
        return Ok(v);
    }
    match top {
        Value::Dict(items) if !items.is_empty() && items.iter().all(|(_, v)| is_tensor(v)) => Ok(top),
        Value::Dict(items) => Err(CheckpointError::NoModelKey {
            path: path.to_path_buf(),
            key: key.to_string(),
            keys: items.iter().map(|(k, _)| key_text(k)).collect::<Vec<_>>().join(", "),
        }),
        other => Err(CheckpointError::NotAStateDict {
            path: path.to_path_buf(),
            detail: format!("the checkpoint holds a {}, not a dict", other.kind()),
        }),
    }
}

fn is_tensor(v: &Value) -> bool {
    matches!(v, Value::Tensor(_) | Value::Array(_))
}

fn key_text(k: &Value) -> String {
    match k {
        Value::Str(s) => s.clone(),
        other => format!("<{}>", other.kind()),
    }
}

/// Every `name -> tensor` entry of a dict value, tensors read from `storages`.
pub fn materialize(path: &Path, dict: &Value, storages: &mut Storages) -> Result<StateDict, CheckpointError> {
    let not_sd = |detail: String| CheckpointError::NotAStateDict { path: path.to_path_buf(), detail };
    let Value::Dict(items) = dict else {
        return Err(not_sd(format!("the state dict is a {}, not a dict", dict.kind())));
    };
    storages.expect_uses(items.iter().filter_map(|(_, v)| match v {
        Value::Tensor(t) => Some(t.storage.key.as_str()),
        _ => None,
    }));
    let mut out = StateDict::new();
    for (k, v) in items {
        let Value::Str(name) = k else { return Err(not_sd(format!("a key is a {}, not a string", k.kind()))) };
        let tensor = match v {
            Value::Tensor(t) => storages.tensor(name, t)?,
            Value::Array(a) => array_to_tensor(path, name, a)?,
            other => return Err(not_sd(format!("entry `{name}` is a {}, not a tensor", other.kind()))),
        };
        out.insert(name.clone(), tensor);
    }
    Ok(out)
}
