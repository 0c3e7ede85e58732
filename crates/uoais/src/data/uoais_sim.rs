//! UOAIS-Sim training-data reader (DATA.md §1): the COCO-style annotation file plus colour and
//! depth PNGs, as `adet/data/uoais.py::load_uoais_json` and the training mapper consume them.
//!
//! Layout: `<root>/annotations/coco_anns_uoais_sim_<split>.json`, images under `<root>/<split>/`
//! (`file_name` / `depth_file_name` are relative to it). `open` also accepts the folder that
//! contains `UOAIS-Sim/` (the official `datasets/` folder).
//!
//! The official loader only copes with compressed RLE; this reader also takes uncompressed RLE
//! (list counts) and polygons (rasterised like pycocotools, [`polygon`]). Masks are decoded per
//! sample, so opening a 50 000-image set costs only the JSON parse and one stat per file.

pub mod polygon;

use crate::structures::rle::Rle;
use anyhow::{bail, Context, Result};
use serde::Deserialize;
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

/// `occluded_rate ≥ 0.05` ⇒ occluded (the training label, TRAINING.md §2 `gt_occludeds`).
pub const OCCLUDED_RATE_THRESHOLD: f64 = 0.05;

/// A mask as stored in the JSON, decoded on demand.
#[derive(Debug, Clone, PartialEq)]
pub enum MaskSource {
    /// pycocotools compressed counts string.
    Compressed { height: usize, width: usize, counts: String },
    /// Uncompressed RLE (list counts).
    Runs(Rle),
    /// Polygon list `[[x0, y0, x1, y1, …], …]` (union of the parts).
    Polygons(Vec<Vec<f64>>),
}

impl MaskSource {
    /// Row-major 0/1 mask of an `h × w` image.
    pub fn decode(&self, h: usize, w: usize) -> Result<Vec<u8>> {
        match self {
            MaskSource::Compressed { height, width, counts } => {
                check_size(*height, *width, h, w)?;
                Ok(Rle::from_counts_string(counts, h, w)?.decode()?)
            }
            MaskSource::Runs(rle) => {
                check_size(rle.height, rle.width, h, w)?;
                Ok(rle.decode()?)
            }
            MaskSource::Polygons(p) => Ok(polygon::mask_from_polygons(p, h, w)),
        }
    }
}

fn check_size(mh: usize, mw: usize, h: usize, w: usize) -> Result<()> {
    if (mh, mw) != (h, w) {
        bail!("mask size {mh}x{mw} differs from the image size {h}x{w}");
    }
    Ok(())
}

#[derive(Debug, Clone)]
pub struct AnnotationRecord {
    pub id: u64,
    pub category_id: i64,
    pub iscrowd: bool,
    /// XYWH as stored.
    pub bbox: [f64; 4],
    /// Amodal mask (`segmentation`).
    pub amodal: MaskSource,
    pub visible: MaskSource,
    /// `occluded_mask`; when absent, amodal ∧ ¬visible is used.
    pub occluded: Option<MaskSource>,
    pub occluded_rate: f64,
}

#[derive(Debug, Clone)]
pub struct ImageRecord {
    pub id: u64,
    pub file_name: String,
    pub depth_file_name: String,
    pub height: usize,
    pub width: usize,
    pub annotations: Vec<AnnotationRecord>,
}

/// One decoded instance.
#[derive(Debug, Clone)]
pub struct Instance {
    pub id: u64,
    pub category_id: i64,
    pub iscrowd: bool,
    pub bbox: [f64; 4],
    /// Row-major 0/1 masks, H×W.
    pub amodal: Vec<u8>,
    pub visible: Vec<u8>,
    pub occluded: Vec<u8>,
    pub occluded_rate: f64,
    /// `occluded_rate ≥ 0.05`.
    pub is_occluded: bool,
}

/// One decoded image with its instances.
#[derive(Debug, Clone)]
pub struct Sample {
    pub image_id: u64,
    pub height: usize,
    pub width: usize,
    /// RGB, row-major H×W×3 (the official pipeline flips it to BGR).
    pub colour: Vec<u8>,
    /// Raw 16-bit depth values (UOAIS-Sim: 0.1 mm; the training mapper clips to [2500, 15000]).
    pub depth: Vec<u16>,
    pub instances: Vec<Instance>,
}

#[derive(Debug, Clone)]
pub struct UoaisSimDataset {
    pub annotation_file: PathBuf,
    pub image_root: PathBuf,
    /// Sorted by image id (the official loading order).
    pub images: Vec<ImageRecord>,
}

// ---- JSON shapes -------------------------------------------------------------------------

#[derive(Deserialize)]
struct RawFile {
    images: Vec<RawImage>,
    annotations: Vec<RawAnnotation>,
    #[serde(default)]
    categories: Vec<RawCategory>,
}

#[derive(Deserialize)]
struct RawCategory {
    id: i64,
}

#[derive(Deserialize)]
struct RawImage {
    id: u64,
    file_name: String,
    depth_file_name: String,
    height: usize,
    width: usize,
}

#[derive(Deserialize)]
struct RawAnnotation {
    id: u64,
    image_id: u64,
    #[serde(default = "one")]
    category_id: i64,
    #[serde(default)]
    iscrowd: u8,
    bbox: Vec<f64>,
    segmentation: RawMask,
    visible_mask: RawMask,
    #[serde(default)]
    occluded_mask: Option<RawMask>,
    occluded_rate: f64,
    #[serde(default)]
    ignore: Option<serde_json::Value>,
}

fn one() -> i64 {
    1
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawMask {
    Rle { size: [usize; 2], counts: RawCounts },
    Polygons(Vec<Vec<f64>>),
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawCounts {
    Compressed(String),
    Runs(Vec<u32>),
}

fn mask_source(m: RawMask, what: &str, ann: u64) -> Result<MaskSource> {
    Ok(match m {
        RawMask::Rle { size: [h, w], counts: RawCounts::Compressed(counts) } => MaskSource::Compressed { height: h, width: w, counts },
        RawMask::Rle { size: [h, w], counts: RawCounts::Runs(counts) } => {
            MaskSource::Runs(Rle::from_counts(counts, h, w).with_context(|| format!("annotation {ann}: {what}"))?)
        }
        RawMask::Polygons(p) => {
            if let Some(bad) = p.iter().find(|poly| poly.len() < 6 || poly.len() % 2 != 0) {
                bail!("annotation {ann}: {what} polygon has {} coordinates (need an even number ≥ 6)", bad.len());
            }
            if p.iter().flatten().any(|v| !v.is_finite()) {
                bail!("annotation {ann}: {what} polygon has a non-finite coordinate");
            }
            MaskSource::Polygons(p)
        }
    })
}

fn rle_size(m: &MaskSource) -> Option<(usize, usize)> {
    match m {
        MaskSource::Compressed { height, width, .. } => Some((*height, *width)),
        MaskSource::Runs(r) => Some((r.height, r.width)),
        MaskSource::Polygons(_) => None,
    }
}

impl UoaisSimDataset {
    /// Opens split `split` ("train", "val") of the UOAIS-Sim folder `root` (or of
    /// `root/UOAIS-Sim` when `root` is the folder above it).
    pub fn open(root: &Path, split: &str) -> Result<UoaisSimDataset> {
        let json = |r: &Path| r.join("annotations").join(format!("coco_anns_uoais_sim_{split}.json"));
        let nested = root.join("UOAIS-Sim");
        let root = if !json(root).exists() && json(&nested).exists() { nested } else { root.to_path_buf() };
        UoaisSimDataset::from_files(&json(&root), &root.join(split))
    }

    /// Opens an annotation file whose image paths are relative to `image_root`.
    pub fn from_files(annotation_file: &Path, image_root: &Path) -> Result<UoaisSimDataset> {
        let bytes = std::fs::read(annotation_file).with_context(|| format!("cannot read annotation file {}", annotation_file.display()))?;
        let raw: RawFile = serde_json::from_slice(&bytes)
            .with_context(|| format!("{} is not a UOAIS-Sim annotation file", annotation_file.display()))?;
        let ctx = |e: anyhow::Error| e.context(format!("in {}", annotation_file.display()));
        let mut images: BTreeMap<u64, ImageRecord> = BTreeMap::new();
        for im in raw.images {
            if im.height == 0 || im.width == 0 {
                return Err(ctx(anyhow::anyhow!("image {} has size {}x{}", im.id, im.height, im.width)));
            }
            let rec = ImageRecord {
                id: im.id,
                file_name: im.file_name,
                depth_file_name: im.depth_file_name,
                height: im.height,
                width: im.width,
                annotations: Vec::new(),
            };
            if images.insert(im.id, rec).is_some() {
                return Err(ctx(anyhow::anyhow!("duplicate image id {}", im.id)));
            }
        }
        let categories: HashSet<i64> = raw.categories.iter().map(|c| c.id).collect();
        let mut ann_ids = HashSet::new();
        for a in raw.annotations {
            if !ann_ids.insert(a.id) {
                return Err(ctx(anyhow::anyhow!("duplicate annotation id {}", a.id)));
            }
            if let Some(v) = &a.ignore {
                if !(v.as_f64() == Some(0.0) || v.as_bool() == Some(false) || v.is_null()) {
                    return Err(ctx(anyhow::anyhow!("annotation {} has ignore = {v} (the official loader asserts 0)", a.id)));
                }
            }
            if a.bbox.len() != 4 || a.bbox.iter().any(|v| !v.is_finite()) {
                return Err(ctx(anyhow::anyhow!("annotation {}: bbox must be 4 finite numbers", a.id)));
            }
            if !(0.0..=1.0).contains(&a.occluded_rate) {
                return Err(ctx(anyhow::anyhow!("annotation {}: occluded_rate {} outside [0, 1]", a.id, a.occluded_rate)));
            }
            if !categories.is_empty() && !categories.contains(&a.category_id) {
                return Err(ctx(anyhow::anyhow!("annotation {}: category {} is not listed in categories", a.id, a.category_id)));
            }
            let Some(img) = images.get_mut(&a.image_id) else {
                return Err(ctx(anyhow::anyhow!("annotation {} refers to image {}, which is not listed", a.id, a.image_id)));
            };
            let rec = AnnotationRecord {
                id: a.id,
                category_id: a.category_id,
                iscrowd: a.iscrowd != 0,
                bbox: [a.bbox[0], a.bbox[1], a.bbox[2], a.bbox[3]],
                amodal: mask_source(a.segmentation, "segmentation", a.id).map_err(ctx)?,
                visible: mask_source(a.visible_mask, "visible_mask", a.id).map_err(ctx)?,
                occluded: a.occluded_mask.map(|m| mask_source(m, "occluded_mask", a.id)).transpose().map_err(ctx)?,
                occluded_rate: a.occluded_rate,
            };
            for m in [Some(&rec.amodal), Some(&rec.visible), rec.occluded.as_ref()].into_iter().flatten() {
                if let Some((h, w)) = rle_size(m) {
                    if (h, w) != (img.height, img.width) {
                        return Err(ctx(anyhow::anyhow!(
                            "annotation {}: mask size {h}x{w} differs from image {} size {}x{}",
                            a.id,
                            img.id,
                            img.height,
                            img.width
                        )));
                    }
                }
            }
            img.annotations.push(rec);
        }
        let ds = UoaisSimDataset {
            annotation_file: annotation_file.to_path_buf(),
            image_root: image_root.to_path_buf(),
            images: images.into_values().collect(),
        };
        for (i, im) in ds.images.iter().enumerate() {
            for p in [ds.colour_path(i), ds.depth_path(i)] {
                if !p.is_file() {
                    bail!("image {}: file {} is missing (listed in {})", im.id, p.display(), annotation_file.display());
                }
            }
        }
        Ok(ds)
    }

    pub fn len(&self) -> usize {
        self.images.len()
    }

    pub fn is_empty(&self) -> bool {
        self.images.is_empty()
    }

    pub fn colour_path(&self, i: usize) -> PathBuf {
        self.image_root.join(&self.images[i].file_name)
    }

    pub fn depth_path(&self, i: usize) -> PathBuf {
        self.image_root.join(&self.images[i].depth_file_name)
    }

    /// Reads and decodes image `i` (colour, depth, every annotation's masks).
    pub fn get(&self, i: usize) -> Result<Sample> {
        let Some(rec) = self.images.get(i) else { bail!("sample {i} out of range (dataset has {})", self.images.len()) };
        let (h, w) = (rec.height, rec.width);
        let cp = self.colour_path(i);
        let colour = image::open(&cp).with_context(|| format!("cannot read colour image {}", cp.display()))?.to_rgb8();
        if (colour.height() as usize, colour.width() as usize) != (h, w) {
            bail!("{}: {}x{} but the annotation file says {h}x{w}", cp.display(), colour.height(), colour.width());
        }
        let dp = self.depth_path(i);
        let depth = read_depth(&dp, h, w)?;
        let mut instances = Vec::with_capacity(rec.annotations.len());
        for a in &rec.annotations {
            let ctx = |what: &str| format!("image {} annotation {}: cannot decode {what}", rec.id, a.id);
            let amodal = a.amodal.decode(h, w).with_context(|| ctx("segmentation"))?;
            let visible = a.visible.decode(h, w).with_context(|| ctx("visible_mask"))?;
            let occluded = match &a.occluded {
                Some(m) => m.decode(h, w).with_context(|| ctx("occluded_mask"))?,
                None => amodal.iter().zip(&visible).map(|(&am, &v)| am & (v ^ 1)).collect(),
            };
            instances.push(Instance {
                id: a.id,
                category_id: a.category_id,
                iscrowd: a.iscrowd,
                bbox: a.bbox,
                amodal,
                visible,
                occluded,
                occluded_rate: a.occluded_rate,
                is_occluded: a.occluded_rate >= OCCLUDED_RATE_THRESHOLD,
            });
        }
        Ok(Sample { image_id: rec.id, height: h, width: w, colour: colour.into_raw(), depth, instances })
    }
}

/// A single-channel depth PNG as raw u16 values (8-bit files are widened unchanged).
fn read_depth(path: &Path, h: usize, w: usize) -> Result<Vec<u16>> {
    let img = image::open(path).with_context(|| format!("cannot read depth image {}", path.display()))?;
    let (ih, iw) = (img.height() as usize, img.width() as usize);
    if (ih, iw) != (h, w) {
        bail!("{}: {ih}x{iw} but the annotation file says {h}x{w}", path.display());
    }
    Ok(match img {
        image::DynamicImage::ImageLuma16(b) => b.into_raw(),
        image::DynamicImage::ImageLuma8(b) => b.into_raw().into_iter().map(u16::from).collect(),
        other => bail!("{}: depth must be a single-channel PNG, found {:?}", path.display(), other.color()),
    })
}
