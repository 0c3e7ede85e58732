//! Evaluation: the official UOAIS metrics (OSD / OCID P/R/F, F@.75, mIoU, occlusion
//! classification) number for number, and COCO mask AP/AR (WISDOM).
//!
//! Data flow: readers (`crate::data::{osd, ocid, wisdom}`) give per-image ground truth
//! ([`crate::data::ground_truth::ImageGt`]); predictions come from a model or from saved per-image JSON files
//! ([`crate::output::predictions`]); [`visible`] and [`amodal`] score one image; [`aggregate`] averages over a
//! dataset as the official scripts do; [`dataset`] drives a whole dataset and [`report`] prints
//! the paper's tables. [`quirks`] documents which official behaviours are reproduced.

pub mod aggregate;
pub mod amodal;
pub mod boundary;
pub mod coco;
pub mod dataset;
pub mod json;
pub mod image;
pub mod model_predictor;
pub mod munkres;
pub mod order;
pub mod prf;
pub mod quirks;
pub mod report;
pub mod visible;

pub use quirks::Quirks;
