//! Periodic training checkpoints that a run resumes from bit-identically: the weights
//! (safetensors, official names — loadable by `uoais infer`), the momentum buffers, and the
//! loop state. Every random draw of training is a function of (seed, iteration) or
//! (seed, sample index), so the loop state is just the counters. Files are written atomically
//! and `last_checkpoint` is updated last, so a kill at any moment leaves a consistent checkpoint.

use crate::checkpoint::{load_state_dict, save_safetensors, StateDict};
use crate::util::atomic::write_atomic;
use anyhow::{bail, Context, Result};
use candle_core::Tensor;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// File naming the newest complete checkpoint (detectron2's convention).
pub const LAST_CHECKPOINT: &str = "last_checkpoint";
pub const STATE_VERSION: u32 = 1;

/// The loop's counters.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TrainState {
    pub version: u32,
    /// Iterations completed = the next iteration to run (0-based).
    pub iteration: u64,
    /// Samples taken from the loader's stream.
    pub samples_consumed: u64,
    pub seed: u64,
    pub max_iter: u64,
    pub ims_per_batch: u64,
}

/// A checkpoint read back.
#[derive(Debug)]
pub struct Resume {
    pub name: String,
    pub weights: StateDict,
    pub momentum: HashMap<String, Tensor>,
    pub state: TrainState,
}

fn paths(dir: &Path, name: &str) -> (PathBuf, PathBuf, PathBuf) {
    (
        dir.join(format!("{name}.safetensors")),
        dir.join(format!("{name}.optim.safetensors")),
        dir.join(format!("{name}.state.json")),
    )
}

/// detectron2's checkpoint name after the iteration with 0-based index `last_done`.
pub fn checkpoint_name(last_done: u64) -> String {
    format!("model_{last_done:07}")
}

/// Writes `name` (weights, optimizer, state) and then points `last_checkpoint` at it.
pub fn save(dir: &Path, name: &str, weights: &StateDict, momentum: &HashMap<String, Tensor>, state: &TrainState) -> Result<()> {
    let (w, o, s) = paths(dir, name);
    let meta = HashMap::from([("format".to_string(), "uoais-rs".to_string()), ("iteration".to_string(), state.iteration.to_string())]);
    save_safetensors(&w, weights, meta.clone())?;
    let momentum: StateDict = momentum.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    save_safetensors(&o, &momentum, meta)?;
    write_atomic(&s, serde_json::to_string_pretty(state)?.as_bytes())?;
    write_atomic(&dir.join(LAST_CHECKPOINT), name.as_bytes())?;
    Ok(())
}

/// Saves only the weights (e.g. `model_final`) after `iterations` completed iterations,
/// without touching `last_checkpoint`.
pub fn save_weights(path: &Path, weights: &StateDict, iterations: u64) -> Result<()> {
    let meta = HashMap::from([("format".to_string(), "uoais-rs".to_string()), ("iteration".to_string(), iterations.to_string())]);
    save_safetensors(path, weights, meta)?;
    Ok(())
}

/// The checkpoint `last_checkpoint` names, if the folder has one.
pub fn load_latest(dir: &Path) -> Result<Option<Resume>> {
    let marker = dir.join(LAST_CHECKPOINT);
    if !marker.exists() {
        return Ok(None);
    }
    let name = std::fs::read_to_string(&marker).with_context(|| format!("cannot read {}", marker.display()))?;
    let name = name.trim().to_string();
    if name.is_empty() || name.contains('/') || name.contains('\\') {
        bail!("{}: `{name}` is not a checkpoint name", marker.display());
    }
    let (w, o, s) = paths(dir, &name);
    let weights = load_state_dict(&w).with_context(|| format!("checkpoint {name}: weights"))?;
    let momentum = load_state_dict(&o).with_context(|| format!("checkpoint {name}: optimizer state"))?.into_iter().collect();
    let text = std::fs::read_to_string(&s).with_context(|| format!("cannot read {}", s.display()))?;
    let state: TrainState = serde_json::from_str(&text).with_context(|| format!("{} is not a training state", s.display()))?;
    if state.version != STATE_VERSION {
        bail!("{}: state version {} (this build reads {STATE_VERSION})", s.display(), state.version);
    }
    Ok(Some(Resume { name, weights, momentum, state }))
}
