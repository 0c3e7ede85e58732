//! Per-image prediction JSON (format defined once, in `eval::predictions`): boxes, scores,
//! occlusion and the three masks as COCO RLE (pycocotools-compatible counts strings).
//! Written atomically; `uoais eval --predictions` reads these files back.

use crate::output::predictions::{ImagePredictions, InstancePrediction};
use crate::structures::{AmodalInstances, BitMask};
use crate::structures::rle::{Rle, RleJson};
use anyhow::{bail, Context, Result};
use std::path::Path;

/// The JSON record of `inst`, for the colour image named `image`.
pub fn from_instances(image: &str, inst: &AmodalInstances) -> ImagePredictions {
    let rle = |m: &BitMask| m.to_rle().to_json();
    let instances = (0..inst.len())
        .map(|i| InstancePrediction {
            bbox: inst.boxes[i].map(f64::from),
            score: inst.scores[i] as f64,
            occluded: inst.occluded[i],
            occlusion_score: Some(inst.occlusion_scores[i] as f64),
            visible_mask: rle(&inst.visible_masks[i]),
            amodal_mask: rle(&inst.amodal_masks[i]),
            invisible_mask: Some(rle(&inst.invisible_masks[i])),
        })
        .collect();
    ImagePredictions {
        image: image.to_string(),
        height: inst.image_size.0,
        width: inst.image_size.1,
        instances,
        foreground: None,
        occlusion_graph: None,
        geometry: None,
        source: None,
    }
}

/// Decodes a record back into instances (class 0), checking every mask's size. A missing
/// invisible mask is recomputed as amodal XOR visible (zeroed when not occluded).
pub fn to_instances(p: &ImagePredictions) -> Result<AmodalInstances> {
    let mut out = AmodalInstances::empty((p.height, p.width));
    for (i, inst) in p.instances.iter().enumerate() {
        let decode = |j: &RleJson, what: &str| -> Result<BitMask> {
            if j.size != [p.height, p.width] {
                bail!("instance {i}: {what} has size {:?}, the image is {}x{}", j.size, p.height, p.width);
            }
            let rle = Rle::from_json(j).with_context(|| format!("instance {i}: bad {what} RLE"))?;
            Ok(BitMask::from_rle(&rle)?)
        };
        let visible = decode(&inst.visible_mask, "visible_mask")?;
        let amodal = decode(&inst.amodal_mask, "amodal_mask")?;
        let invisible = match &inst.invisible_mask {
            Some(j) => decode(j, "invisible_mask")?,
            None if inst.occluded => amodal.xor(&visible)?,
            None => BitMask::new(p.height, p.width),
        };
        out.boxes.push(inst.bbox.map(|v| v as f32));
        out.scores.push(inst.score as f32);
        out.classes.push(0);
        out.occluded.push(inst.occluded);
        out.occlusion_scores.push(inst.occlusion_score.unwrap_or(1.0) as f32);
        out.visible_masks.push(visible);
        out.amodal_masks.push(amodal);
        out.invisible_masks.push(invisible);
    }
    Ok(out)
}

/// Writes `{image, height, width, instances: [...]}` to `path` atomically.
pub fn write_json(path: &Path, image: &str, inst: &AmodalInstances) -> Result<()> {
    from_instances(image, inst).write(path)
}

pub fn read_json(path: &Path) -> Result<ImagePredictions> {
    ImagePredictions::read(path)
}
