//! Turning head outputs into image-size results (spec §9): mask pasting, the two
//! detector_postprocess stages, and the `AmodalInstances` result type.

pub mod detector_postprocess;
pub mod occlusion;
pub mod paste;

pub use crate::structures::{AmodalInstances, BitMask, RawDetections};
pub use detector_postprocess::{postprocess, stage1, stage2, Stage1, MASK_THRESHOLD};
pub use paste::paste_masks_in_image;
