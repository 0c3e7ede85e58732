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

/// Which model an entry point runs, from the config and weights it was given — the one rule the
/// CLI, the service, the Python package and the ROS node share: neither → the shipped model;
/// weights alone → with the official RGB-D config (`rgbd`, as before the shipped model existed);
/// a config alone names an architecture, not a trained model, and is refused (each entry point
/// words that in its own options).
#[derive(Debug, Clone, Copy)]
pub enum ModelChoice<'a> {
    Shipped(ShippedModel),
    Files { config: &'a str, weights: &'a std::path::Path },
    ConfigWithoutWeights(&'a str),
}

impl<'a> ModelChoice<'a> {
    pub fn from_options(config: Option<&'a str>, weights: Option<&'a std::path::Path>) -> ModelChoice<'a> {
        match (config, weights) {
            (None, None) => ModelChoice::Shipped(DEFAULT_MODEL),
            (c, Some(weights)) => ModelChoice::Files { config: c.unwrap_or("rgbd"), weights },
            (Some(c), None) => ModelChoice::ConfigWithoutWeights(c),
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn the_model_choice_rule() {
        assert!(matches!(ModelChoice::from_options(None, None), ModelChoice::Shipped(m) if m.name == DEFAULT_MODEL.name));
        let w = Path::new("w.pth");
        assert!(matches!(ModelChoice::from_options(None, Some(w)), ModelChoice::Files { config: "rgbd", weights } if weights == w));
        assert!(matches!(ModelChoice::from_options(Some("depth"), Some(w)), ModelChoice::Files { config: "depth", .. }));
        assert!(matches!(ModelChoice::from_options(Some("depth"), None), ModelChoice::ConfigWithoutWeights("depth")));
    }
}
