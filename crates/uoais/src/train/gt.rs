//! Ground truth of one training image: what the mapper hands the model (TRAINING.md §2.8).

use anyhow::{bail, Result};

/// One image's target `Instances`: boxes and three binary masks per instance, full resolution.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GtInstances {
    pub height: usize,
    pub width: usize,
    /// XYXY (`gt_boxes`; recomputed from the amodal masks in training).
    pub boxes: Vec<[f32; 4]>,
    /// `gt_classes` (all 0 for UOAIS).
    pub classes: Vec<i64>,
    /// `gt_masks`: amodal masks, `height·width` bytes of 0/1 each.
    pub amodal_masks: Vec<Vec<u8>>,
    /// `gt_visible_masks`.
    pub visible_masks: Vec<Vec<u8>>,
    /// `gt_occluded_masks`.
    pub occluded_masks: Vec<Vec<u8>>,
    /// `gt_occluded_rate` as annotated (not recomputed after cropping).
    pub occluded_rate: Vec<f32>,
}

/// `occluded_rate ≥ 0.05`: the occlusion classification target.
pub const OCCLUDED_RATE_THRESHOLD: f32 = 0.05;

impl GtInstances {
    pub fn len(&self) -> usize {
        self.boxes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.boxes.is_empty()
    }

    /// Checks that every per-instance field has one entry per instance and masks the image size.
    pub fn validate(&self) -> Result<()> {
        let n = self.len();
        let hw = self.height * self.width;
        if self.classes.len() != n || self.occluded_rate.len() != n {
            bail!("ground truth: {n} boxes but {} classes, {} occluded rates", self.classes.len(), self.occluded_rate.len());
        }
        for (what, masks) in
            [("amodal", &self.amodal_masks), ("visible", &self.visible_masks), ("occluded", &self.occluded_masks)]
        {
            if masks.len() != n {
                bail!("ground truth: {n} boxes but {} {what} masks", masks.len());
            }
            if let Some(m) = masks.iter().find(|m| m.len() != hw) {
                bail!("ground truth: a {what} mask has {} pixels, image is {}x{}", m.len(), self.width, self.height);
            }
        }
        Ok(())
    }

    /// `gt_occludeds`: 1 where the occluded rate reaches [`OCCLUDED_RATE_THRESHOLD`].
    pub fn occluded(&self) -> Vec<bool> {
        self.occluded_rate.iter().map(|&r| r >= OCCLUDED_RATE_THRESHOLD).collect()
    }

    /// `INPUT.RECOMPUTE_BOXES`: every box becomes the tight box of its amodal mask.
    pub fn recompute_boxes_from_amodal(&mut self) {
        self.boxes = self.amodal_masks.iter().map(|m| mask_bounding_box(m, self.height, self.width)).collect();
    }

    /// detectron2 `filter_empty_instances`: drops instances whose box side is ≤ 1e-5 or whose
    /// amodal mask is empty.
    pub fn remove_empty(&mut self) {
        let keep: Vec<bool> = (0..self.len())
            .map(|i| {
                let b = self.boxes[i];
                b[2] - b[0] > 1e-5 && b[3] - b[1] > 1e-5 && self.amodal_masks[i].iter().any(|&v| v != 0)
            })
            .collect();
        fn filter<T: Clone>(v: &[T], keep: &[bool]) -> Vec<T> {
            v.iter().zip(keep).filter(|(_, &k)| k).map(|(x, _)| x.clone()).collect()
        }
        self.boxes = filter(&self.boxes, &keep);
        self.classes = filter(&self.classes, &keep);
        self.amodal_masks = filter(&self.amodal_masks, &keep);
        self.visible_masks = filter(&self.visible_masks, &keep);
        self.occluded_masks = filter(&self.occluded_masks, &keep);
        self.occluded_rate = filter(&self.occluded_rate, &keep);
    }
}

/// detectron2 `BitMasks.get_bounding_boxes`: (x_min, y_min, x_max + 1, y_max + 1) of the
/// non-zero pixels; all zeros for an empty mask.
pub fn mask_bounding_box(mask: &[u8], height: usize, width: usize) -> [f32; 4] {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0usize, 0usize);
    for y in 0..height {
        let row = &mask[y * width..(y + 1) * width];
        if let Some(first) = row.iter().position(|&v| v != 0) {
            let last = width - 1 - row.iter().rev().position(|&v| v != 0).unwrap_or(0);
            x0 = x0.min(first);
            x1 = x1.max(last);
            y0 = y0.min(y);
            y1 = y;
        }
    }
    if x0 == usize::MAX {
        return [0.0; 4];
    }
    [x0 as f32, y0 as f32, (x1 + 1) as f32, (y1 + 1) as f32]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounding_box_of_a_mask() {
        let (h, w) = (4, 5);
        let mut m = vec![0u8; h * w];
        m[w + 1] = 1;
        m[2 * w + 3] = 1;
        assert_eq!(mask_bounding_box(&m, h, w), [1.0, 1.0, 4.0, 3.0]);
        assert_eq!(mask_bounding_box(&vec![0; h * w], h, w), [0.0; 4]);
    }
}
