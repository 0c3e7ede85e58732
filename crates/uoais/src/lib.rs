//! UOAIS-Net in Rust: unseen object amodal instance segmentation from RGB-D.
//!
//! The module tree follows the data flow of the official detectron2 implementation:
//! `preprocess` → `modeling` (backbone → FPN → proposal generator → ROI heads) →
//! `postprocess` → `output`. `eval`, `data`, `synth` and `train` build on top of it.

pub mod cgnet;
pub mod checkpoint;
pub mod config;
pub mod data;
pub mod eval;
pub mod modeling;
pub mod ops;
pub mod output;
pub mod postprocess;
pub mod predictor;
pub mod preprocess;
pub mod structures;
pub mod synth;
pub mod train;
pub mod util;
