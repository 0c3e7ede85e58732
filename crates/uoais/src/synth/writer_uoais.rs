//! The UOAIS-Sim on-disk layout (DATA.md §1, the layout of tests/fixtures/tiny_rgbd/tiny_dataset):
//!
//! ```text
//! <root>/annotations/coco_anns_uoais_sim_<split>.json
//! <root>/<split>/{tabletop,bin}/color/%06d.png   8-bit RGB
//! <root>/<split>/{tabletop,bin}/depth/%06d.png   16-bit, 0.1 mm units (0 = no measurement)
//! <root>/annotations/occlusion_order_<split>.json exact occlusion relations (crate::scene::truth)
//! ```
//!
//! JSON fields follow the official example: `bbox` = tight box of the amodal mask, `area` = amodal
//! pixel count, `segmentation` = amodal RLE, `visible_mask`, `occluded_mask` (compressed RLE),
//! `visible_bbox`, `occluded_rate`, `category_id` 1, `iscrowd` 0. Image ids start at 1.

use super::generate::SynthSample;
use super::png_out::{quantise_depth, write_gray16, write_rgb8};
use super::mask_rle::encode_within;
use crate::structures::rle::RleJson;
use crate::util::atomic::write_atomic;
use anyhow::{bail, Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// UOAIS-Sim depth unit (m): files store tenths of a millimetre.
pub const DEPTH_UNIT_M: f64 = 0.0001;

#[derive(Debug, Clone, Serialize)]
pub struct CocoImage {
    pub id: u64,
    pub file_name: String,
    pub depth_file_name: String,
    pub width: usize,
    pub height: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct CocoAnnotation {
    pub id: u64,
    pub image_id: u64,
    pub category_id: u64,
    pub iscrowd: u8,
    pub bbox: [f64; 4],
    pub area: u64,
    pub segmentation: RleJson,
    pub visible_mask: RleJson,
    pub visible_bbox: [f64; 4],
    pub occluded_mask: RleJson,
    pub occluded_rate: f64,
}

/// The JSON records of one written image (annotation ids are given when the file is assembled).
#[derive(Debug, Clone)]
pub struct ImageEntry {
    pub image: CocoImage,
    pub annotations: Vec<CocoAnnotation>,
    /// Who hides whom (instance indices = annotation order of this image).
    pub occlusion: crate::scene::truth::OcclusionTruth,
}

pub fn annotation_path(root: &Path, split: &str) -> PathBuf {
    root.join("annotations").join(format!("coco_anns_uoais_sim_{split}.json"))
}

fn rle(mask: &[u8], h: usize, w: usize, bbox: [f64; 4]) -> Result<RleJson> {
    if mask.len() != h * w {
        bail!("mask has {} pixels, the image {h}x{w}", mask.len());
    }
    Ok(encode_within(mask, h, w, bbox).to_json())
}

/// Writes colour and depth of image `index` under `<root>/<split>/` and returns its records.
pub fn write_sample(root: &Path, split: &str, index: u64, s: &SynthSample) -> Result<ImageEntry> {
    let (w, h) = (s.render.width, s.render.height);
    let folder = s.scene.kind.folder();
    let file_name = format!("{folder}/color/{index:06}.png");
    let depth_file_name = format!("{folder}/depth/{index:06}.png");
    let base = root.join(split);
    write_rgb8(&base.join(&file_name), &s.colour, w, h)?;
    write_gray16(&base.join(&depth_file_name), &quantise_depth(&s.depth, DEPTH_UNIT_M), w, h)?;
    let image_id = index + 1;
    let mut annotations = Vec::with_capacity(s.instances.len());
    for inst in &s.instances {
        annotations.push(CocoAnnotation {
            id: 0,
            image_id,
            category_id: 1,
            iscrowd: 0,
            bbox: inst.bbox,
            area: inst.amodal_area,
            segmentation: rle(&inst.amodal, h, w, inst.bbox)?,
            visible_mask: rle(&inst.visible, h, w, inst.visible_bbox)?,
            visible_bbox: inst.visible_bbox,
            // The occluded part lies inside the amodal box.
            occluded_mask: rle(&inst.occluded_mask(), h, w, inst.bbox)?,
            occluded_rate: inst.occluded_rate,
        });
    }
    let occlusion = super::occlusion_order::occlusion_truth(s, &file_name);
    Ok(ImageEntry { image: CocoImage { id: image_id, file_name, depth_file_name, width: w, height: h }, annotations, occlusion })
}

#[derive(Serialize)]
struct Category {
    id: u64,
    name: &'static str,
    supercategory: &'static str,
}

#[derive(Serialize)]
struct CocoFile<'a> {
    info: serde_json::Value,
    licenses: Vec<serde_json::Value>,
    images: Vec<&'a CocoImage>,
    annotations: Vec<CocoAnnotation>,
    categories: Vec<Category>,
}

/// Assembles the annotation file from the entries (in the given order; ids 1, 2, … over all
/// annotations) and writes it atomically.
pub fn write_annotations(root: &Path, split: &str, entries: &[ImageEntry], info: serde_json::Value) -> Result<PathBuf> {
    let mut annotations = Vec::new();
    for e in entries {
        for a in &e.annotations {
            let mut a = a.clone();
            a.id = annotations.len() as u64 + 1;
            annotations.push(a);
        }
    }
    let file = CocoFile {
        info,
        licenses: Vec::new(),
        images: entries.iter().map(|e| &e.image).collect(),
        annotations,
        categories: vec![Category { id: 1, name: "object", supercategory: "object" }],
    };
    let path = annotation_path(root, split);
    let bytes = serde_json::to_vec(&file).context("cannot serialise the annotations")?;
    write_atomic(&path, &bytes)?;
    let order = crate::scene::truth::OcclusionTruthFile {
        info: super::occlusion_order::info(),
        images: entries.iter().map(|e| crate::scene::truth::OcclusionTruthImage { image_id: e.image.id, truth: e.occlusion.clone() }).collect(),
    };
    let order_path = root.join("annotations").join(super::occlusion_order::uoais_sim_file(split));
    write_atomic(&order_path, &serde_json::to_vec(&order).context("cannot serialise the occlusion relations")?)?;
    Ok(path)
}
