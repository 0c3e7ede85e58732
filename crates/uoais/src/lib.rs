//! UOAIS-Net in Rust: unseen object amodal instance segmentation from RGB-D.
//!
//! Given an RGB-D image of a cluttered table or bin, [`Predictor`] finds every object instance
//! and returns, per instance, the box, the visible mask, the amodal mask (the whole object,
//! hidden parts included) and whether it is occluded, number for number as the official
//! detectron2 implementation.
//!
//! ```
//! use std::path::Path;
//! use uoais::{config::yaml::resolve_config, read_depth_with, read_rgb, DepthOptions, Predictor};
//! # fn main() -> anyhow::Result<()> {
//! # let fixture = Path::new("../../tests/fixtures/tiny_rgbd");
//! # let (config, weights) = (fixture.join("config.yaml"), fixture.join("model_final.pth"));
//! # let (color, depth) = (fixture.join("rgb.png"), fixture.join("depth.png"));
//! // `config`: a preset name ("rgbd", "depth") or a detectron2 YAML file.
//! let cfg = resolve_config(config.to_str().unwrap())?;
//! let predictor = Predictor::load(&cfg, &weights, &candle_core::Device::Cpu)?;
//! let rgb = read_rgb(&color)?; // 8-bit colour
//! let depth = read_depth_with(&depth, &DepthOptions::default())?; // 16-bit, millimetres
//! let found = predictor.predict(Some(&rgb), Some(&depth))?.instances;
//! for i in 0..found.len() {
//!     let (visible, amodal) = (&found.visible_masks[i], &found.amodal_masks[i]);
//!     println!(
//!         "box {:?} score {:.2} occluded {}: {} visible of {} amodal pixels",
//!         found.boxes[i], found.scores[i], found.occluded[i], visible.count(), amodal.count()
//!     );
//! }
//! # Ok(())
//! # }
//! ```
//!
//! # Public face
//! * [`structures`]: boxes, masks, COCO RLE, [`AmodalInstances`] — the vocabulary of results;
//! * [`config`]: the model configuration, the official presets and the YAML loader;
//! * [`DEFAULT_MODEL`]: our own trained depth-only model, compiled in ([`model_zoo`]);
//! * [`Predictor`] and the input readers ([`read_rgb`], [`read_depth_with`], …);
//! * checkpoints: [`load_state_dict`], [`save_torch`] (`.pth` export), [`save_safetensors`];
//! * [`output`]: the saved-predictions JSON format and the visualisation;
//! * [`scene`]: the occlusion graph, retrieval planning ([`plan_retrieval`]) and the exact
//!   occlusion relations of synthetic scenes;
//! * evaluation: [`evaluate_dataset`], [`Dataset`], [`ModelEvaluator`], [`Report`];
//! * training: [`run_training`] with a [`TrainJob`]; synthetic data: [`write_dataset`];
//! * [`Foreground`]: the CG-Net foreground filter of the official scripts;
//! * [`ConvPolicy`]: how convolutions run (a value in [`config::UoaisConfig::conv`]).
//!
//! # Layers
//! The rooms follow the data flow of detectron2 and import downward only (a test checks it):
//! `util` → `structures` → `ops` → `config` → `checkpoint` → `preprocess` → `data` →
//! `modeling` → `cgnet` → `postprocess` → `scene` → `output` → `predictor` → `model_zoo` → `eval` → `synth` → `train`.
//! With the `internals` feature every room is a public module: the developer crate
//! (`uoais-dev`: parity harness, benchmarks) and the stage-level parity tests use them. They
//! are not a stable API.
//!
//! Comments cite the specification of the official code in the repository's `docs/spec/`
//! (`spec §N` = `docs/spec/ARCHITECTURE.md §N`).

// Without `internals`, stage-level helpers that only the developer crate and the parity tests
// call are unused inside the crate.
#![cfg_attr(not(feature = "internals"), allow(dead_code, unused_imports))]

pub mod config;
pub mod model_zoo;
pub mod output;
pub mod scene;
pub mod structures;

macro_rules! rooms {
    ($($room:ident),* $(,)?) => {
        $(
            #[cfg(feature = "internals")]
            pub mod $room;
            #[cfg(not(feature = "internals"))]
            pub(crate) mod $room;
        )*
    };
}

rooms!(cgnet, checkpoint, data, eval, modeling, ops, postprocess, predictor, preprocess, synth, train, util);

pub use cgnet::Foreground;
pub use checkpoint::{check_finite, load_state_dict, save_safetensors, save_torch, CheckpointError, StateDict};
pub use eval::dataset::{evaluate_dataset, saved_predictions, Dataset, DatasetKind, EvalOptions, Sample};
pub use eval::model_predictor::ModelEvaluator;
pub use eval::report::Report;
pub use eval::Quirks;
pub use ops::conv::{ConvPolicy, Lowering, Tile, TrainingPrecision};
pub use modeling::roi_heads::fast_rcnn::RoiThresholds;
pub use model_zoo::{ModelChoice, ShippedModel, DEFAULT_MODEL};
pub use predictor::{PredictOptions, Prediction, Predictor};
pub use preprocess::{
    check_pair, decode_depth_with, decode_rgb, depth_from_values, read_depth, read_depth_with, read_rgb, DepthImage, DepthOptions, DepthProblem,
    DepthScale, DepthStats, ImageU8, InputError, ModelInput, RgbImage,
};
pub use scene::{build_graph, plan_retrieval, GraphOptions, OcclusionGraph, RetrievalPlan, Rule};
pub use structures::AmodalInstances;
pub use synth::{write_dataset, DatasetOptions, DatasetSummary, Layout, SynthConfig};
pub use train::job::{run_training, InitMode, PeriodicEvalSpec, TrainJob, TrainReport};
pub use train::trainer::{TrainOptions, TrainSummary};
pub use util::timing::StageTimer;
pub use util::trace::Trace;
