//! The values the restricted pickle machine can build. Only data, never code: globals are
//! resolved against a fixed list ([`Callable`]) and "calling" one just builds a description.

use crate::checkpoint::element::ElementType;

#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    None,
    Bool(bool),
    Int(i64),
    /// An integer wider than 64 bits, as little-endian two's-complement bytes (LONG1/LONG4).
    BigInt(Vec<u8>),
    Float(f64),
    Str(String),
    Bytes(Vec<u8>),
    List(Vec<Value>),
    Tuple(Vec<Value>),
    /// Dicts keep insertion order (OrderedDict and dict alike); a repeated key replaces the value.
    Dict(Vec<(Value, Value)>),
    /// A global from the allowed list, not called yet.
    Callable(Callable),
    /// A torch storage named by a persistent id (its bytes live in the zip archive).
    Storage(StorageRef),
    /// A strided view of a storage (`torch._utils._rebuild_tensor_v2`).
    Tensor(TensorRef),
    /// A numpy array (detectron2 model-zoo `.pkl`), data included.
    Array(NdArray),
    /// A numpy dtype descriptor (e.g. `f4`) with its byte order.
    NumpyDtype { descr: String, byte_order: char },
}

/// The globals a checkpoint may reference. Anything else is refused when the GLOBAL opcode is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Callable {
    OrderedDict,
    RebuildTensorV2,
    RebuildTensor,
    RebuildParameter,
    /// `torch.FloatStorage` and friends: only ever used as a tag inside a persistent id.
    StorageType(ElementType),
    NumpyReconstruct,
    NumpyNdarray,
    NumpyDtype,
    /// `_codecs.encode(str, "latin1")`: how Python 3 writes `bytes` in pickle protocol 2.
    CodecsEncode,
}

#[derive(Debug, Clone, PartialEq)]
pub struct StorageRef {
    pub element: ElementType,
    /// Record name below `<archive>/data/`.
    pub key: String,
    /// Element count the pickle declares (the record length is what is checked).
    pub numel: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TensorRef {
    pub storage: StorageRef,
    pub offset: usize,
    pub size: Vec<usize>,
    pub stride: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct NdArray {
    pub shape: Vec<usize>,
    pub descr: String,
    pub byte_order: char,
    pub fortran_order: bool,
    pub data: Vec<u8>,
}

impl Value {
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    pub fn as_int(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            Value::Bool(b) => Some(*b as i64),
            _ => None,
        }
    }

    /// The entry of a dict under a string key.
    pub fn get(&self, key: &str) -> Option<&Value> {
        match self {
            Value::Dict(items) => items.iter().rev().find(|(k, _)| k.as_str() == Some(key)).map(|(_, v)| v),
            _ => None,
        }
    }

    /// A short description for error messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Value::None => "None",
            Value::Bool(_) => "bool",
            Value::Int(_) | Value::BigInt(_) => "int",
            Value::Float(_) => "float",
            Value::Str(_) => "str",
            Value::Bytes(_) => "bytes",
            Value::List(_) => "list",
            Value::Tuple(_) => "tuple",
            Value::Dict(_) => "dict",
            Value::Callable(_) => "global",
            Value::Storage(_) => "storage",
            Value::Tensor(_) => "tensor",
            Value::Array(_) => "numpy array",
            Value::NumpyDtype { .. } => "numpy dtype",
        }
    }
}
