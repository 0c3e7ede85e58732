//! The allowed pickle globals and what "calling" them builds. Nothing is executed: each call
//! only checks its arguments and returns a data description.

use super::value::{Callable, NdArray, StorageRef, TensorRef, Value};
use crate::checkpoint::element::ElementType;

/// Resolves `module.name` against the allowed list; `None` means refused.
pub fn resolve(module: &str, name: &str) -> Option<Callable> {
    let numpy_core = matches!(module, "numpy.core.multiarray" | "numpy._core.multiarray");
    Some(match (module, name) {
        ("collections", "OrderedDict") => Callable::OrderedDict,
        ("torch._utils", "_rebuild_tensor_v2") => Callable::RebuildTensorV2,
        ("torch._utils", "_rebuild_tensor") => Callable::RebuildTensor,
        ("torch._utils", "_rebuild_parameter") => Callable::RebuildParameter,
        ("torch", storage) => Callable::StorageType(ElementType::from_torch_storage(storage)?),
        (_, "_reconstruct") if numpy_core => Callable::NumpyReconstruct,
        ("numpy", "ndarray") => Callable::NumpyNdarray,
        ("numpy", "dtype") => Callable::NumpyDtype,
        ("_codecs", "encode") => Callable::CodecsEncode,
        _ => return None,
    })
}

/// REDUCE / NEWOBJ: `callable(*args)`.
pub fn call(callable: Callable, args: Vec<Value>) -> Result<Value, String> {
    match callable {
        Callable::OrderedDict => ordered_dict(args),
        Callable::RebuildTensorV2 | Callable::RebuildTensor => rebuild_tensor(args),
        Callable::RebuildParameter => match args.into_iter().next() {
            Some(t @ Value::Tensor(_)) => Ok(t),
            other => Err(format!("_rebuild_parameter expects a tensor, got {}", kind_of(other.as_ref()))),
        },
        Callable::NumpyReconstruct => Ok(Value::Array(NdArray {
            shape: vec![0],
            descr: "u1".into(),
            byte_order: '|',
            fortran_order: false,
            data: Vec::new(),
        })),
        Callable::NumpyDtype => match args.first() {
            Some(Value::Str(d)) => Ok(Value::NumpyDtype { descr: d.clone(), byte_order: '=' }),
            other => Err(format!("numpy.dtype expects a string, got {}", kind_of(other))),
        },
        Callable::CodecsEncode => codecs_encode(args),
        Callable::StorageType(_) | Callable::NumpyNdarray => Err(format!("{callable:?} cannot be called")),
    }
}

/// BUILD: `obj.__setstate__(state)`. Dict and tensor state (attributes such as `_metadata`)
/// carries nothing a state dict needs and is dropped.
pub fn build(obj: Value, state: Value) -> Result<Value, String> {
    match obj {
        Value::Dict(_) | Value::Tensor(_) => Ok(obj),
        Value::Array(_) => set_array_state(state),
        Value::NumpyDtype { descr, .. } => {
            // (version, byte_order, subarray, names, fields, elsize, alignment, flags)
            let order = match &state {
                Value::Tuple(items) => items.get(1).and_then(Value::as_str).and_then(|s| s.chars().next()),
                _ => None,
            };
            Ok(Value::NumpyDtype { descr, byte_order: order.unwrap_or('=') })
        }
        other => Err(format!("BUILD on a {} is not supported", other.kind())),
    }
}

fn kind_of(v: Option<&Value>) -> &'static str {
    v.map(Value::kind).unwrap_or("nothing")
}

fn ordered_dict(args: Vec<Value>) -> Result<Value, String> {
    let mut items = Vec::new();
    if let Some(Value::List(pairs)) = args.into_iter().next() {
        for pair in pairs {
            match pair {
                Value::Tuple(mut kv) | Value::List(mut kv) if kv.len() == 2 => {
                    let v = kv.pop().unwrap_or(Value::None);
                    let k = kv.pop().unwrap_or(Value::None);
                    items.push((k, v));
                }
                other => return Err(format!("OrderedDict expects (key, value) pairs, got a {}", other.kind())),
            }
        }
    }
    Ok(Value::Dict(items))
}

fn usize_of(v: &Value, what: &str) -> Result<usize, String> {
    match v.as_int() {
        Some(i) if i >= 0 => Ok(i as usize),
        _ => Err(format!("{what} must be a non-negative int, got {v:?}")),
    }
}

fn usizes(v: &Value, what: &str) -> Result<Vec<usize>, String> {
    match v {
        Value::Tuple(items) | Value::List(items) => items.iter().map(|i| usize_of(i, what)).collect(),
        other => Err(format!("{what} must be a tuple, got a {}", other.kind())),
    }
}

/// `_rebuild_tensor_v2(storage, storage_offset, size, stride, requires_grad, backward_hooks[, metadata])`.
fn rebuild_tensor(args: Vec<Value>) -> Result<Value, String> {
    let storage: StorageRef = match args.first() {
        Some(Value::Storage(s)) => s.clone(),
        other => return Err(format!("_rebuild_tensor_v2 expects a storage first, got {}", kind_of(other))),
    };
    if args.len() < 4 {
        return Err(format!("_rebuild_tensor_v2 expects at least 4 arguments, got {}", args.len()));
    }
    let offset = usize_of(&args[1], "storage offset")?;
    let size = usizes(&args[2], "tensor size")?;
    let stride = usizes(&args[3], "tensor stride")?;
    if size.len() != stride.len() {
        return Err(format!("tensor size {size:?} and stride {stride:?} differ in length"));
    }
    Ok(Value::Tensor(TensorRef { storage, offset, size, stride }))
}

fn codecs_encode(args: Vec<Value>) -> Result<Value, String> {
    let text = match args.first() {
        Some(Value::Str(s)) => s,
        other => return Err(format!("_codecs.encode expects a str, got {}", kind_of(other))),
    };
    let encoding = args.get(1).and_then(Value::as_str).unwrap_or("utf-8");
    match encoding {
        "latin1" | "latin-1" | "iso-8859-1" => text
            .chars()
            .map(|c| u8::try_from(c as u32).map_err(|_| format!("character {c:?} is not latin-1")))
            .collect::<Result<Vec<u8>, String>>()
            .map(Value::Bytes),
        "utf-8" | "utf8" => Ok(Value::Bytes(text.as_bytes().to_vec())),
        other => Err(format!("_codecs.encode with encoding {other:?} is not supported")),
    }
}

/// numpy `ndarray.__setstate__((version, shape, dtype, is_fortran, rawdata))`.
fn set_array_state(state: Value) -> Result<Value, String> {
    let mut items = match state {
        Value::Tuple(items) => items,
        other => return Err(format!("numpy array state must be a tuple, got a {}", other.kind())),
    };
    if items.len() == 5 {
        items.remove(0);
    }
    if items.len() != 4 {
        return Err(format!("numpy array state has {} fields, expected 4 or 5", items.len()));
    }
    let shape = usizes(&items[0], "array shape")?;
    let (descr, byte_order) = match &items[1] {
        Value::NumpyDtype { descr, byte_order } => (descr.clone(), *byte_order),
        other => return Err(format!("numpy array dtype must be a dtype, got a {}", other.kind())),
    };
    let fortran_order = matches!(items[2], Value::Bool(true)) || items[2].as_int() == Some(1);
    let data = match std::mem::replace(&mut items[3], Value::None) {
        Value::Bytes(b) => b,
        // Python 2 `str` data that happened to be valid UTF-8 was kept as text; its bytes are unchanged.
        Value::Str(s) => s.into_bytes(),
        other => return Err(format!("numpy array data must be bytes, got a {} (object arrays are not supported)", other.kind())),
    };
    Ok(Value::Array(NdArray { shape, descr, byte_order, fortran_order, data }))
}
