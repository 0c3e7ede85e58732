//! Everything that can go wrong reading a checkpoint or matching it against a model.

use std::fmt;
use std::path::PathBuf;

/// A tensor whose shape in the checkpoint differs from what the model asked for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Misshape {
    pub name: String,
    pub expected: Vec<usize>,
    pub found: Vec<usize>,
}

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    // The OS error is part of the message and deliberately not the `source`: a `{:#}` chain
    // would print it twice.
    #[error("cannot read {}: {cause}", path.display())]
    Io { path: PathBuf, cause: std::io::Error },

    #[error("{}: the file is truncated or damaged ({detail})", path.display())]
    Truncated { path: PathBuf, detail: String },

    #[error("{}: not a checkpoint (neither a torch zip archive, a pickle nor safetensors; it starts with bytes {head})", path.display())]
    NotACheckpoint { path: PathBuf, head: String },

    #[error("{}: malformed pickle at byte {offset}: {detail}", path.display())]
    BadPickle { path: PathBuf, offset: usize, detail: String },

    #[error("{}: the pickle references the global `{module}.{name}`, which is not on the list of allowed globals (it was not executed)", path.display())]
    ForbiddenGlobal { path: PathBuf, module: String, name: String },

    #[error("{}: tensor `{tensor}`: the archive has no storage record `{record}`", path.display())]
    MissingStorage { path: PathBuf, tensor: String, record: String },

    #[error("{}: tensor `{tensor}`: its storage `{key}` holds {available} elements, but {view} needs {needed}", path.display())]
    StorageTooSmall {
        path: PathBuf,
        tensor: String,
        key: String,
        available: usize,
        needed: usize,
        /// The view, e.g. "size [2, 3] with stride [3, 1] at offset 1".
        view: String,
    },

    #[error("{}: tensor `{tensor}`: unsupported dtype {dtype}", path.display())]
    UnsupportedDtype { path: PathBuf, tensor: String, dtype: String },

    #[error("{}: no `{key}` entry in the checkpoint (top-level keys: {keys})", path.display())]
    NoModelKey { path: PathBuf, key: String, keys: String },

    #[error("{}: not a state dict: {detail}", path.display())]
    NotAStateDict { path: PathBuf, detail: String },

    #[error("{}: bad safetensors file: {detail}", path.display())]
    BadSafetensors { path: PathBuf, detail: String },

    #[error("{}: unsupported checkpoint: {detail}", path.display())]
    Unsupported { path: PathBuf, detail: String },

    #[error("{}: tensor `{tensor}`: {cause}", path.display())]
    Tensor { path: PathBuf, tensor: String, cause: Box<candle_core::Error> },

    #[error("cannot write {}: {detail}", path.display())]
    Write { path: PathBuf, detail: String },

    /// The state dict does not fit the model (strict loading).
    #[error("{}", MismatchDisplay { checkpoint, missing, unexpected, misshaped })]
    Mismatch { checkpoint: String, missing: Vec<String>, unexpected: Vec<String>, misshaped: Vec<Misshape> },

    /// Weights holding NaN or ±inf (a diverged training run, or a damaged file without checksum).
    #[error("{checkpoint}: tensor `{tensor}` holds {count} of {numel} values that are NaN or infinite")]
    NonFinite { checkpoint: String, tensor: String, count: usize, numel: usize },

    /// The model constructor failed for a reason other than the checkpoint's content.
    #[error("building the model from {checkpoint} failed: {error}")]
    Build { checkpoint: String, error: Box<candle_core::Error> },
}

/// How many names of each list the Mismatch message shows.
const SHOWN: usize = 20;

struct MismatchDisplay<'a> {
    checkpoint: &'a str,
    missing: &'a [String],
    unexpected: &'a [String],
    misshaped: &'a [Misshape],
}

impl fmt::Display for MismatchDisplay<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} does not fit the model: {} missing, {} unexpected, {} with a wrong shape",
            self.checkpoint,
            self.missing.len(),
            self.unexpected.len(),
            self.misshaped.len()
        )?;
        list(f, "missing (the model needs them, the checkpoint lacks them)", self.missing.iter().map(|s| s.to_string()))?;
        list(f, "unexpected (in the checkpoint, never used by the model)", self.unexpected.iter().map(|s| s.to_string()))?;
        list(
            f,
            "wrong shape",
            self.misshaped.iter().map(|m| format!("{}: model {:?}, checkpoint {:?}", m.name, m.expected, m.found)),
        )
    }
}

fn list(f: &mut fmt::Formatter<'_>, title: &str, items: impl ExactSizeIterator<Item = String>) -> fmt::Result {
    let n = items.len();
    if n == 0 {
        return Ok(());
    }
    write!(f, "\n  {title} [{n}]:")?;
    for item in items.take(SHOWN) {
        write!(f, "\n    {item}")?;
    }
    if n > SHOWN {
        write!(f, "\n    ... and {} more", n - SHOWN)?;
    }
    Ok(())
}
