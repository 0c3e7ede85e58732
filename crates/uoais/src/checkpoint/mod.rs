//! Checkpoint reading and strict matching against model constructors.
//!
//! Formats (sniffed from the content, not the extension): `torch.save` zip archives
//! (detectron2 `model_final.pth`: `{"model": state_dict, "trainer"|"optimizer"|..., "iteration"}`,
//! or a bare state dict), bare pickles with numpy arrays (detectron2 model-zoo `.pkl`), and
//! `.safetensors`. The pickle interpreter is our own and refuses every global outside a short
//! list, so loading never runs code from the file.

mod element;
mod error;
mod finite;
mod numpy_array;
pub mod pickle;
mod recorder;
mod safetensors_io;
mod state_dict;
mod strict;
mod torch_file;
mod torch_writer;

pub use element::ElementType;
pub use error::{CheckpointError, Misshape};
pub use finite::{check_finite, count_non_finite};
pub use recorder::{record_shapes, Fill, RequestedTensor, ShapeRecorder};
pub use strict::{build_lenient, build_strict, LoadReport, StrictLoader};
pub use torch_writer::{save_torch, RECORD_ALIGNMENT};

use std::collections::HashMap;
use std::path::Path;

/// Parameter and buffer tensors by their PyTorch module path, on the CPU (floats as f32,
/// integers in their own type).
pub type StateDict = std::collections::BTreeMap<String, candle_core::Tensor>;

/// The default key detectron2 stores the model under.
pub const MODEL_KEY: &str = "model";

/// A checkpoint's model weights plus what little else a consumer needs.
#[derive(Debug)]
pub struct Checkpoint {
    pub model: StateDict,
    /// Top-level `iteration` (detectron2 checkpointer), if present.
    pub iteration: Option<i64>,
    /// Top-level keys of the file, in order (e.g. model, trainer, iteration).
    pub keys: Vec<String>,
}

/// Reads the model state dict of a checkpoint (`model` entry, or a bare state dict).
pub fn load_state_dict(path: &Path) -> Result<StateDict, CheckpointError> {
    Ok(load_checkpoint(path, MODEL_KEY)?.model)
}

/// Reads a checkpoint, taking the state dict from the top-level entry `key`.
pub fn load_checkpoint(path: &Path, key: &str) -> Result<Checkpoint, CheckpointError> {
    let io = |cause| CheckpointError::Io { path: path.to_path_buf(), cause };
    let head = read_head(path).map_err(io)?;
    let is_safetensors_name = path.extension().is_some_and(|e| e == "safetensors");
    let whole = || std::fs::read(path).map_err(io);
    let (top, mut storages) = match sniff(&head) {
        // Zip records are read one at a time: a large checkpoint is never held twice.
        Format::Zip => torch_file::open_zip(path)?,
        Format::Pickle => torch_file::open_pickle(path, &whole()?)?,
        Format::Safetensors => return safetensors_checkpoint(path, &whole()?),
        Format::Unknown if is_safetensors_name => return safetensors_checkpoint(path, &whole()?),
        Format::Unknown => {
            let bytes = head;
            let hex: Vec<String> = bytes.iter().take(8).map(|b| format!("{b:02x}")).collect();
            let head = match known_file_kind(&bytes) {
                Some(kind) => format!("{}: {kind}", hex.join(" ")),
                None => hex.join(" "),
            };
            return Err(CheckpointError::NotACheckpoint { path: path.to_path_buf(), head });
        }
    };
    let dict = state_dict::select(path, &top, key)?;
    let model = state_dict::materialize(path, dict, &mut storages)?;
    let keys = match &top {
        Value::Dict(items) => items.iter().filter_map(|(k, _)| k.as_str().map(str::to_string)).collect(),
        _ => Vec::new(),
    };
    let iteration = top.get("iteration").and_then(Value::as_int);
    Ok(Checkpoint { model, iteration, keys })
}

use pickle::Value;

fn safetensors_checkpoint(path: &Path, bytes: &[u8]) -> Result<Checkpoint, CheckpointError> {
    let model = safetensors_io::read(path, bytes)?;
    Ok(Checkpoint { model, iteration: None, keys: Vec::new() })
}

/// Reads a `.safetensors` state dict held in memory (weights shipped inside the binary);
/// `label` names it in messages.
pub fn state_dict_from_safetensors(label: &Path, bytes: &[u8]) -> Result<StateDict, CheckpointError> {
    safetensors_io::read(label, bytes)
}

/// Writes a state dict as `.safetensors` (atomically), with optional string metadata.
pub fn save_safetensors(path: &Path, state: &StateDict, metadata: HashMap<String, String>) -> Result<(), CheckpointError> {
    safetensors_io::write(path, state, metadata)
}

/// Learnable-or-buffer element count of a state dict (sum of tensor sizes).
pub fn element_count(state: &StateDict) -> usize {
    state.values().map(|t| t.elem_count()).sum()
}

/// What a file that is not a checkpoint most likely is, from its first bytes (a swapped
/// argument: an image or a YAML config given as the weights).
fn known_file_kind(head: &[u8]) -> Option<&'static str> {
    const KINDS: [(&[u8], &str); 5] = [
        (b"\x89PNG", "a PNG image"),
        (b"\xff\xd8\xff", "a JPEG image"),
        (b"\x93NUMPY", "a NumPy array"),
        (b"MODEL:", "a YAML config"),
        (b"_BASE_", "a YAML config"),
    ];
    KINDS.iter().find(|(magic, _)| head.starts_with(magic)).map(|&(_, kind)| kind)
}

fn read_head(path: &Path) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let mut head = Vec::with_capacity(16);
    std::fs::File::open(path)?.take(16).read_to_end(&mut head)?;
    Ok(head)
}

enum Format {
    Zip,
    Pickle,
    Safetensors,
    Unknown,
}

fn sniff(bytes: &[u8]) -> Format {
    if bytes.starts_with(b"PK\x03\x04") || bytes.starts_with(b"PK\x05\x06") {
        Format::Zip
    } else if bytes.first() == Some(&0x80) && bytes.get(1).is_some_and(|&p| p <= 5) {
        Format::Pickle
    } else if bytes.len() >= 9 && bytes[8] == b'{' {
        Format::Safetensors
    } else {
        Format::Unknown
    }
}
