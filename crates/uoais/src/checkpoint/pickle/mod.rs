//! A small, restricted pickle interpreter for checkpoints: it builds data and refuses every
//! global outside a fixed list (torch tensor rebuilding, OrderedDict, numpy arrays).

mod globals;
mod machine;
mod value;

pub use machine::{unpickle, PickleError, PickleErrorKind};
pub use value::{Callable, NdArray, StorageRef, TensorRef, Value};
