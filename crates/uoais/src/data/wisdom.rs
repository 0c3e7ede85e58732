//! WISDOM-real (high resolution) in the authors' COCO conversion (DATA.md §4).
//!
//! `<root>/annotations/coco_anns_wisdom_test.json` (or any file given explicitly) lists the
//! images (`file_name`, `depth_file_name` relative to `<root>`, `height`, `width`) and one
//! annotation per object with the amodal `segmentation`, `visible_mask`, `occluded_mask`
//! (compressed RLE, all mandatory) and `occluded_rate`.

use crate::data::coco::{parse_segmentation, CocoApi, CocoGt};
use anyhow::{anyhow, bail, Context, Result};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The default test annotation file below the root.
pub const TEST_ANNOTATIONS: &str = "annotations/coco_anns_wisdom_test.json";

/// Occlusion GT takes part iff `occluded_rate > 0.05` (EVALUATION.md §8.2).
pub const OCCLUDED_RATE_MIN: f64 = 0.05;

#[derive(Debug, Clone)]
pub struct WisdomImage {
    pub id: i64,
    /// `file_name` without its extension: the key of its predictions file.
    pub key: String,
    pub rgb: PathBuf,
    pub depth: PathBuf,
    pub height: usize,
    pub width: usize,
}

#[derive(Debug, Clone)]
pub struct WisdomDataset {
    pub annotations: PathBuf,
    pub images: Vec<WisdomImage>,
    /// Amodal (`segmentation`), visible (`visible_mask`) and occlusion (`occluded_mask`, only
    /// annotations with `occluded_rate > 0.05`) ground truth.
    pub amodal: CocoGt,
    pub visible: CocoGt,
    pub occlusion: CocoGt,
}

impl WisdomDataset {
    pub fn open(root: &Path, annotations: Option<&Path>, api: CocoApi) -> Result<WisdomDataset> {
        let path = annotations.map(Path::to_path_buf).unwrap_or_else(|| root.join(TEST_ANNOTATIONS));
        let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read WISDOM annotations {}", path.display()))?;
        let v: Value = serde_json::from_str(&text).with_context(|| format!("{} is not valid JSON", path.display()))?;
        let ctx = || format!("in {}", path.display());
        for (k, a) in v.get("annotations").and_then(Value::as_array).map(|a| a.as_slice()).unwrap_or(&[]).iter().enumerate() {
            for key in ["segmentation", "visible_mask", "occluded_mask"] {
                let m = a.get(key).ok_or_else(|| anyhow!("annotations[{k}] has no \"{key}\" (mandatory for WISDOM)")).with_context(ctx)?;
                parse_segmentation(m, &format!("annotations[{k}].{key}")).with_context(ctx)?;
            }
        }
        let occluded = |a: &Value| a.get("occluded_rate").and_then(Value::as_f64).unwrap_or(0.0) > OCCLUDED_RATE_MIN;
        let amodal = CocoGt::from_value(&v, "segmentation", api, &|_| true).with_context(ctx)?;
        let visible = CocoGt::from_value(&v, "visible_mask", api, &|_| true).with_context(ctx)?;
        let occlusion = CocoGt::from_value(&v, "occluded_mask", api, &occluded).with_context(ctx)?;
        let raw_images = v.get("images").and_then(Value::as_array).map(|a| a.as_slice()).unwrap_or(&[]);
        let mut images = Vec::new();
        for (im, raw) in amodal.images.iter().zip(raw_images) {
            if im.height == 0 || im.width == 0 {
                bail!("{}: image {} has no height/width", path.display(), im.id);
            }
            if im.height.saturating_mul(im.width) > crate::structures::MAX_IMAGE_PIXELS {
                bail!("{}: image {} has an implausible size {}x{} (HxW)", path.display(), im.id, im.height, im.width);
            }
            let depth = raw.get("depth_file_name").and_then(Value::as_str).unwrap_or_default();
            let key = Path::new(&im.file_name).with_extension("").to_string_lossy().replace('\\', "/");
            images.push(WisdomImage { id: im.id, key, rgb: root.join(&im.file_name), depth: root.join(depth), height: im.height, width: im.width });
        }
        Ok(WisdomDataset { annotations: path, images, amodal, visible, occlusion })
    }
}
