//! One image's ground truth as the dataset readers give it and every evaluator consumes.

use crate::structures::bin_mask::{BinMask, LabelMap};

/// Ground truth of one OSD-style image.
#[derive(Debug, Clone)]
pub struct ImageGt {
    pub height: usize,
    pub width: usize,
    /// Visible label image (0 = background).
    pub visible: LabelMap,
    /// `(id, amodal mask)` per amodal annotation file, in the official (sorted path) order.
    pub amodal: Vec<(u32, BinMask)>,
    /// `(id, invisible-region mask)` per occlusion annotation file: the file's existence makes
    /// object `id` "occluded", even when the mask is empty.
    pub occluded: Vec<(u32, BinMask)>,
}

impl ImageGt {
    /// The GT invisible mask of object `id`, if it has an occlusion annotation.
    pub fn occlusion_of(&self, id: u32) -> Option<&BinMask> {
        self.occluded.iter().find(|(i, _)| *i == id).map(|(_, m)| m)
    }
}
