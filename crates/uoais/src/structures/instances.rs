//! The per-image result a consumer receives (spec §9 "Final per-image result", FEATURES.md §4).

use super::bitmask::BitMask;

/// Final instances in descending score order, masks at `image_size`.
#[derive(Debug, Clone, PartialEq)]
pub struct AmodalInstances {
    /// (height, width) of the masks and of the box coordinate frame.
    pub image_size: (usize, usize),
    /// Amodal boxes (x1, y1, x2, y2), absolute pixels.
    pub boxes: Vec<[f32; 4]>,
    pub scores: Vec<f32>,
    /// Always 0 ("object").
    pub classes: Vec<i64>,
    pub occluded: Vec<bool>,
    /// Max softmax probability of the occlusion classifier. Without an occlusion head the
    /// decision comes from the visible/amodal area rule and this is 1.0.
    pub occlusion_scores: Vec<f32>,
    pub visible_masks: Vec<BitMask>,
    pub amodal_masks: Vec<BitMask>,
    /// amodal XOR visible, all-zero for instances classified as not occluded.
    pub invisible_masks: Vec<BitMask>,
}

impl AmodalInstances {
    pub fn empty(image_size: (usize, usize)) -> AmodalInstances {
        AmodalInstances {
            image_size,
            boxes: vec![],
            scores: vec![],
            classes: vec![],
            occluded: vec![],
            occlusion_scores: vec![],
            visible_masks: vec![],
            amodal_masks: vec![],
            invisible_masks: vec![],
        }
    }

    pub fn len(&self) -> usize {
        self.boxes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.boxes.is_empty()
    }

    /// Keeps the instances whose index `keep` returns true for (e.g. a foreground filter).
    pub fn retain(&mut self, keep: impl Fn(usize) -> bool) {
        let idx: Vec<bool> = (0..self.len()).map(keep).collect();
        fn filter<T>(v: &mut Vec<T>, idx: &[bool]) {
            let mut i = 0;
            v.retain(|_| {
                i += 1;
                idx[i - 1]
            });
        }
        filter(&mut self.boxes, &idx);
        filter(&mut self.scores, &idx);
        filter(&mut self.classes, &idx);
        filter(&mut self.occluded, &idx);
        filter(&mut self.occlusion_scores, &idx);
        filter(&mut self.visible_masks, &idx);
        filter(&mut self.amodal_masks, &idx);
        filter(&mut self.invisible_masks, &idx);
    }
}
