//! OSD-style layout (DATA.md §2) so generated scenes can be scored with `uoais eval`:
//!
//! ```text
//! <root>/image_color/<name>.png                  8-bit RGB
//! <root>/disparity/<name>.png                    16-bit depth in millimetres (0 = none)
//! <root>/annotation/<name>.png                   8-bit label image, 0 = background, 1..N objects
//! <root>/amodal_annotation/<name>_<id>.png       0/255 amodal mask of object <id>
//! <root>/occlusion_annotation/<name>_<id>.png    0/255 occluded region, only for occluded objects
//! <root>/occlusion_order/<name>.json             exact occlusion relations (crate::scene::truth)
//! ```
//!
//! `<name>` = `synth%06d` (no underscore, fixed width: the official pairing sorts names and
//! finds an image's files by the substring `<name>_`). "Occluded" uses the same rule as the
//! UOAIS-Sim labels, occluded_rate ≥ 0.05.

use super::generate::SynthSample;
use super::png_out::{quantise_depth, write_gray16, write_gray8, write_rgb8};
use anyhow::{bail, Result};
use std::path::Path;

pub const DEPTH_UNIT_M: f64 = 0.001;

pub fn image_name(index: u64) -> String {
    format!("synth{index:06}")
}

/// Writes all files of image `index`; label ids are 1..N in annotation order.
pub fn write_sample(root: &Path, index: u64, s: &SynthSample) -> Result<()> {
    let (w, h) = (s.render.width, s.render.height);
    if s.instances.len() > 255 {
        bail!("image {index}: {} instances do not fit an 8-bit label image", s.instances.len());
    }
    let name = image_name(index);
    write_rgb8(&root.join("image_color").join(format!("{name}.png")), &s.colour, w, h)?;
    write_gray16(&root.join("disparity").join(format!("{name}.png")), &quantise_depth(&s.depth, DEPTH_UNIT_M), w, h)?;
    let mut labels = vec![0u8; w * h];
    for (k, inst) in s.instances.iter().enumerate() {
        let id = k + 1;
        for (l, &v) in labels.iter_mut().zip(&inst.visible) {
            if v != 0 {
                *l = id as u8;
            }
        }
        let amodal: Vec<u8> = inst.amodal.iter().map(|&v| v * 255).collect();
        write_gray8(&root.join("amodal_annotation").join(format!("{name}_{id}.png")), &amodal, w, h)?;
        if inst.is_occluded() {
            let occ: Vec<u8> = inst.occluded_mask().iter().map(|&v| v * 255).collect();
            write_gray8(&root.join("occlusion_annotation").join(format!("{name}_{id}.png")), &occ, w, h)?;
        }
    }
    write_gray8(&root.join("annotation").join(format!("{name}.png")), &labels, w, h)?;
    let truth = super::occlusion_order::occlusion_truth(s, &name);
    let path = root.join(super::occlusion_order::OSD_DIR).join(format!("{name}.json"));
    crate::util::atomic::write_atomic(&path, &serde_json::to_vec(&truth)?)?;
    Ok(())
}
