//! The vocabulary every layer shares, as detectron2's `structures/`: boxes, masks (a full
//! bit mask, the windowed mask of the evaluation, COCO RLE), the model's raw detections and the
//! final `AmodalInstances`, and the size limits every reader and writer enforces.
//!
//! Nothing here depends on another room of the crate: it sits at the bottom of the import graph.
//!
//! ```
//! use uoais::structures::{BitMask, Rle};
//! let mut mask = BitMask::new(4, 6);
//! mask.set(1, 2, true);
//! mask.set(2, 2, true);
//! // pycocotools-compatible: column-major runs, starting with zeros.
//! let rle = mask.to_rle();
//! assert_eq!(rle.counts, vec![9, 2, 13]);
//! let json = rle.to_json(); // {"size": [4, 6], "counts": "..."}
//! assert_eq!(BitMask::from_rle(&Rle::from_json(&json).unwrap()).unwrap(), mask);
//! ```

pub mod bin_mask;
pub mod bitmask;
pub mod boxes;
pub mod detections;
pub mod instances;
pub mod limits;
pub mod rle;

pub use bin_mask::{BinMask, LabelMap, Rect};
pub use bitmask::BitMask;
pub use detections::{MaskProbs, RawDetections};
pub use instances::AmodalInstances;
pub use limits::MAX_IMAGE_PIXELS;
pub use rle::{Rle, RleJson};
