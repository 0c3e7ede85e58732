//! The two post-processing stages of spec §9 as pure functions:
//! stage 1 (detectron2 `detector_postprocess`): scale boxes to the output size, clip, drop empty
//! boxes, paste the amodal masks; stage 2 (adet `detector_postprocess`): the same box step again,
//! paste the visible masks, occluded = amodal XOR visible, zeroed where not occluded.

use crate::structures::bitmask::BitMask;
use crate::structures::instances::AmodalInstances;
use super::occlusion;
use super::paste::paste_masks_in_image;
use crate::structures::RawDetections;
use anyhow::{bail, Result};

/// Mask threshold of both stages.
pub const MASK_THRESHOLD: f32 = 0.5;

/// Output of stage 1: boxes in output coordinates, amodal masks pasted, visible still 28×28.
#[derive(Debug, Clone, PartialEq)]
pub struct Stage1 {
    pub image_size: (usize, usize),
    pub boxes: Vec<[f32; 4]>,
    pub scores: Vec<f32>,
    pub classes: Vec<i64>,
    pub amodal_masks: Vec<BitMask>,
    pub mask_size: usize,
    pub visible_probs: Vec<f32>,
    pub occlusion_probs: Option<Vec<[f32; 2]>>,
}

/// `Boxes.scale` (float32 multiply by the float32 factor), `Boxes.clip`, then the indices of
/// boxes with width > 0 and height > 0 (`Boxes.nonempty`).
fn scale_clip_nonempty(boxes: &mut [[f32; 4]], from: (usize, usize), to: (usize, usize)) -> Vec<usize> {
    let sx = (to.1 as f64 / from.1 as f64) as f32;
    let sy = (to.0 as f64 / from.0 as f64) as f32;
    let (h, w) = (to.0 as f32, to.1 as f32);
    for b in boxes.iter_mut() {
        *b = [
            (b[0] * sx).clamp(0.0, w),
            (b[1] * sy).clamp(0.0, h),
            (b[2] * sx).clamp(0.0, w),
            (b[3] * sy).clamp(0.0, h),
        ];
    }
    (0..boxes.len()).filter(|&i| boxes[i][2] - boxes[i][0] > 0.0 && boxes[i][3] - boxes[i][1] > 0.0).collect()
}

fn pick<T: Clone>(v: &[T], keep: &[usize]) -> Vec<T> {
    keep.iter().map(|&i| v[i].clone()).collect()
}

fn pick_maps(v: &[f32], mm: usize, keep: &[usize]) -> Vec<f32> {
    keep.iter().flat_map(|&i| v[i * mm..(i + 1) * mm].iter().copied()).collect()
}

fn check_size(size: (usize, usize), what: &str) -> Result<()> {
    if size.0 == 0 || size.1 == 0 {
        bail!("{what} {}x{} is empty", size.0, size.1);
    }
    Ok(())
}

/// Stage 1 to an output of `output_hw` = (H, W) (the network size for the official scripts).
pub fn stage1(raw: &RawDetections, output_hw: (usize, usize)) -> Result<Stage1> {
    raw.validate()?;
    check_size(raw.image_size, "network input size")?;
    check_size(output_hw, "output size")?;
    let mut boxes = raw.boxes.clone();
    let keep = scale_clip_nonempty(&mut boxes, raw.image_size, output_hw);
    let boxes = pick(&boxes, &keep);
    let mm = raw.mask_size * raw.mask_size;
    let amodal_probs = pick_maps(&raw.amodal_probs, mm, &keep);
    Ok(Stage1 {
        image_size: output_hw,
        amodal_masks: paste_masks_in_image(&amodal_probs, raw.mask_size, &boxes, output_hw, MASK_THRESHOLD)?,
        boxes,
        scores: pick(&raw.scores, &keep),
        classes: pick(&raw.classes, &keep),
        mask_size: raw.mask_size,
        visible_probs: pick_maps(&raw.visible_probs, mm, &keep),
        occlusion_probs: raw.occlusion_probs.as_ref().map(|o| pick(o, &keep)),
    })
}

/// Stage 2 (what every official script calls on the model output) to `output_hw`.
pub fn stage2(s1: &Stage1, output_hw: (usize, usize)) -> Result<AmodalInstances> {
    check_size(output_hw, "output size")?;
    let mut boxes = s1.boxes.clone();
    let keep = scale_clip_nonempty(&mut boxes, s1.image_size, output_hw);
    let boxes = pick(&boxes, &keep);
    if output_hw != s1.image_size {
        bail!(
            "stage 2 to {output_hw:?} would leave the amodal masks pasted at {:?}; run stage 1 to the final size",
            s1.image_size
        );
    }
    let mm = s1.mask_size * s1.mask_size;
    let visible_probs = pick_maps(&s1.visible_probs, mm, &keep);
    let visible_masks = paste_masks_in_image(&visible_probs, s1.mask_size, &boxes, output_hw, MASK_THRESHOLD)?;
    let amodal_masks = pick(&s1.amodal_masks, &keep);
    let xor = amodal_masks.iter().zip(&visible_masks).map(|(a, v)| a.xor(v)).collect::<Result<Vec<_>, _>>()?;
    let (occluded, occlusion_scores, invisible_masks) = match &s1.occlusion_probs {
        Some(p) => {
            let (occluded, scores) = occlusion::from_probs(&pick(p, &keep));
            let inv = xor.into_iter().zip(&occluded).map(|(m, &o)| if o { m } else { BitMask::new(output_hw.0, output_hw.1) }).collect();
            (occluded, scores, inv)
        }
        // The area rule's branch leaves the XOR masks as they are.
        None => (occlusion::from_area_ratio(&visible_masks, &amodal_masks), vec![1.0; keep.len()], xor),
    };
    Ok(AmodalInstances {
        image_size: output_hw,
        boxes,
        scores: pick(&s1.scores, &keep),
        classes: pick(&s1.classes, &keep),
        occluded,
        occlusion_scores,
        visible_masks,
        amodal_masks,
        invisible_masks,
    })
}

/// Both stages to `output_hw`: the network size, or e.g. the original camera resolution (boxes
/// are scaled by output/network size, masks pasted at the output size).
pub fn postprocess(raw: &RawDetections, output_hw: (usize, usize)) -> Result<AmodalInstances> {
    stage2(&stage1(raw, output_hw)?, output_hw)
}
