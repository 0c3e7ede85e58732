//! The model shipped inside the library: uoais-rs's own depth-only UOAIS-Net, trained from
//! scratch on `uoais synth` scenes (config, data, seeds and scores: `docs/models/README.md`).
//! It is the default of every entry point that needs a model, so that a fresh build segments
//! real objects without a download. Unlike the official checkpoints (non-commercial research
//! only) its weights carry the project's licence.
//!
//! The files are compiled in (`include_bytes!`), not looked up next to the executable: an
//! installed binary, the Python wheel and the service then all carry the same model.

use crate::checkpoint::{self, StateDict};
use crate::config::yaml::load_yaml_text;
use crate::config::UoaisConfig;
use crate::predictor::Predictor;
use anyhow::{Context, Result};
use candle_core::Device;
use std::path::Path;

/// A model whose config and weights are part of the build.
#[derive(Debug, Clone, Copy)]
pub struct ShippedModel {
    /// Folder of the repository the files come from (`models/<name>/`).
    pub name: &'static str,
    /// One line for users: what the model is and how good it is.
    pub summary: &'static str,
    config_yaml: &'static str,
    weights: &'static [u8],
}

/// The model every command uses when neither weights nor a config are given.
pub const DEFAULT_MODEL: ShippedModel = ShippedModel {
    name: "depth-small",
    summary: "uoais-rs's own depth-only UOAIS-Net (reduced widths, 320x240 input), trained from scratch on \
              synthetic scenes; weaker than the official checkpoints (scores: docs/models/README.md)",
    config_yaml: include_str!("../../../models/depth-small/config.yaml"),
    weights: include_bytes!("../../../models/depth-small/model.safetensors"),
};

impl ShippedModel {
    /// How messages name the compiled-in files.
    pub fn label(&self) -> String {
        format!("models/{}/config.yaml (shipped)", self.name)
    }

    /// How messages and reports name the compiled-in weights.
    pub fn weights_label(&self) -> String {
        format!("models/{}/model.safetensors (shipped)", self.name)
    }

    /// The model's configuration; callers adjust thresholds and the conv policy on it.
    pub fn config(&self) -> Result<UoaisConfig> {
        load_yaml_text(self.config_yaml, Path::new(&self.label()))
    }

    pub fn state_dict(&self) -> Result<StateDict> {
        Ok(checkpoint::state_dict_from_safetensors(Path::new(&self.weights_label()), self.weights)?)
    }

    /// The compiled-in `.safetensors` file.
    pub fn weights(&self) -> &'static [u8] {
        self.weights
    }

    /// The training iterations the weights have seen (the checkpoint's metadata).
    pub fn iterations(&self) -> Option<u64> {
        let (_, meta) = safetensors::SafeTensors::read_metadata(self.weights).ok()?;
        meta.metadata().as_ref()?.get("iteration")?.parse().ok()
    }

    /// A predictor of this model under `cfg` (from [`config`](Self::config), possibly with other
    /// thresholds or conv policy).
    pub fn predictor(&self, cfg: &UoaisConfig, device: &Device) -> Result<Predictor> {
        let state = self.state_dict()?;
        Predictor::from_state_dict(cfg, &state, Path::new(&self.weights_label()), device)
            .with_context(|| format!("cannot load the shipped model {}", self.name))
    }
}
