//! Stage-by-stage comparison with a golden fixture of the official implementation (the layout
//! of `tests/fixtures/tiny_rgbd`: `activations.safetensors`, `model_final.pth`, `config.yaml`,
//! `rgb.png`, `depth.png`).
//!
//! Every stage is fed the reference's own input for that stage, so an error in one stage cannot
//! hide or cause one in another; the last check runs the whole pipeline from the image files and
//! matches its final instances one-to-one with the reference's.

mod report;
mod stages;
pub mod step_fixture;
pub mod train_step;

pub use report::{Check, ParityReport};

use uoais::checkpoint;
use uoais::config::{yaml, UoaisConfig};
use uoais::predictor::Predictor;
use crate::fixture::Fixture;
use anyhow::{Context, Result};
use candle_core::{Device, Tensor};
use std::path::Path;

/// What a parity run produced: the checks and our tensors under the reference's names.
pub struct ParityRun {
    pub report: ParityReport,
    pub tensors: Vec<(String, Tensor)>,
}

/// Runs every stage whose inputs `dir` holds; the others are listed as skipped ("not in
/// fixture"). The config comes from `dir/config.yaml` unless `cfg` is given; the weights from
/// `dir/model_final.pth`, or, without it, from the weight recipe (`recipe.json` +
/// `small_tensors.safetensors`) of the full-width fixtures.
pub fn run(dir: &Path, cfg: Option<UoaisConfig>) -> Result<ParityRun> {
    run_on(dir, cfg, &Device::Cpu)
}

/// [`run`] with the model (and the reference tensors fed to it) on `device`; the tolerances
/// are the same.
pub fn run_on(dir: &Path, cfg: Option<UoaisConfig>, device: &Device) -> Result<ParityRun> {
    let fixture = Fixture::open_on(dir, device)?;
    let cfg = match cfg {
        Some(c) => c,
        None => yaml::load_yaml(&dir.join("config.yaml"))?,
    };
    let mut weights = dir.join("model_final.pth");
    let state = if !weights.is_file() && crate::recipe::has_recipe(dir) {
        weights = dir.join("recipe.json");
        crate::recipe::load_recipe_state_dict(dir)?
    } else {
        checkpoint::load_state_dict(&weights)?
    };
    let predictor = Predictor::from_state_dict(&cfg, &state, &weights, device)
        .with_context(|| format!("cannot build the model of {}", dir.display()))?;
    let mut ctx = stages::Ctx::new(&fixture, &predictor);
    stages::preprocess(&mut ctx)?;
    stages::backbone(&mut ctx)?;
    stages::rpn(&mut ctx)?;
    stages::box_branch(&mut ctx)?;
    stages::mask_heads(&mut ctx)?;
    stages::postprocess(&mut ctx)?;
    stages::end_to_end(&mut ctx)?;
    Ok(ctx.finish())
}

/// Writes our tensors (under the reference's names) to a safetensors file, atomically.
pub fn write_tensors(path: &Path, tensors: &[(String, Tensor)]) -> Result<()> {
    let mut map = std::collections::BTreeMap::new();
    for (name, t) in tensors {
        map.insert(name.clone(), t.to_device(&Device::Cpu)?.contiguous()?);
    }
    checkpoint::save_safetensors(path, &map, Default::default())
        .with_context(|| format!("cannot write {}", path.display()))
}
