//! Training UOAIS-Net (TRAINING.md): targets, losses, solver, data pipeline and the loop.

pub mod augment;
pub mod calibrate;
pub mod checkpointing;
pub mod dataset;
pub mod gt;
pub mod init;
pub mod job;
pub mod loader;
pub mod losses;
pub mod lr_schedule;
pub mod mapper;
pub mod mask_targets;
pub mod matcher;
pub mod metrics;
pub mod model_train;
pub mod params;
pub mod periodic_eval;
pub mod pretrained;
pub mod rng;
pub mod roi_targets;
pub mod rpn_targets;
pub mod sampler;
pub mod sampling;
pub mod solver;
pub mod trainer;
