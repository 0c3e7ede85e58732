//! COCO mask / box AP and AR equal to pycocotools' Python `COCOeval` (class-agnostic WISDOM
//! evaluation, EVALUATION.md §8).
//!
//! [`crate::data::coco`] reads ground truth and detection JSON (compressed or uncompressed RLE),
//! [`cocoeval`] is the evaluate → accumulate → summarize pipeline with pycocotools' exact
//! parameters, orderings and floating-point steps.

pub mod cocoeval;

pub use cocoeval::{evaluate, CocoStats, IouType};
pub use crate::data::coco::{CocoApi, CocoGt, Detection};
