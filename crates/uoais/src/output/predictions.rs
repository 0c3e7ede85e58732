//! The saved-predictions format: one JSON file per image, written by the inference side
//! (`uoais infer`) and read by `uoais eval --predictions DIR`.
//!
//! ```json
//! {
//!   "image": "learn6.png",
//!   "height": 480,
//!   "width": 640,
//!   "instances": [
//!     {
//!       "box": [x1, y1, x2, y2],
//!       "score": 0.97,
//!       "occluded": true,
//!       "occlusion_score": 0.88,
//!       "visible_mask":   {"size": [480, 640], "counts": "…"},
//!       "amodal_mask":    {"size": [480, 640], "counts": "…"},
//!       "invisible_mask": {"size": [480, 640], "counts": "…"}
//!     }
//!   ],
//!   "occlusion_graph": {"num_instances": 2, "edges": [{"occluder": 1, "occludee": 0, "pixels": 812, …}],
//!                       "layers": [1, 0], "broken_cycles": [], "rejected": [], "used_depth": true, "options": {…}}
//! }
//! ```
//!
//! * Masks are pycocotools-compatible compressed RLE ([`crate::structures::rle::RleJson`]), at the
//!   evaluation resolution: 480×640 for OSD / OCID (the official evaluation's `IMG_SIZE`), the
//!   annotation file's `height × width` for WISDOM. Every mask's `size` must equal
//!   `[height, width]`.
//! * `box` is the predicted amodal box in pixels, `[x1, y1, x2, y2]` (detectron2 `pred_boxes`).
//! * `occluded` is the model's occlusion class (`pred_occlusions == 1`); `occlusion_score` its
//!   probability (optional, not used by any metric).
//! * `invisible_mask` (optional) is the occluded region as the inference writes it (amodal XOR
//!   visible, empty for non-occluded instances). The OSD metrics recompute it from the amodal and
//!   visible masks, as the official code does; WISDOM's occlusion AP uses it when present.
//! * Instances should be in descending score order, as the model emits them; the reader
//!   stable-sorts by descending score anyway, because the visible label map is painted in that
//!   order and instance i gets label i + 1.
//!
//! File names: `DIR/<key>.json`, where `<key>` is the image's key in its dataset
//! ([`crate::eval::dataset::Sample::key`]): OSD `learn6`; OCID
//! `ARID20/floor/bottom/seq01/<frame>` (the colour path below the root, without `rgb/` and the
//! extension); WISDOM the `file_name` of the annotation file without its extension.

use crate::scene::graph::OcclusionGraph;
use crate::structures::bin_mask::BinMask;
use crate::structures::rle::{Rle, RleJson};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One image's predictions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImagePredictions {
    /// The colour image these predictions are for (informational).
    pub image: String,
    pub height: usize,
    pub width: usize,
    pub instances: Vec<InstancePrediction>,
    /// CG-Net foreground mask (`uoais eval --cgnet`), `[height, width]`: when present, the OSD /
    /// OCID metrics apply the evaluation's foreground filter (EVALUATION.md §1.5) to these
    /// unfiltered instances.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub foreground: Option<RleJson>,
    /// Who hides whom among `instances` (indices into that list, in file order): directed edges,
    /// layers, broken cycles ([`crate::scene::graph`]). Written by `uoais infer`; optional.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub occlusion_graph: Option<OcclusionGraph>,
    /// Per-instance 3-D (camera frame, metres) and the table plane (`uoais infer --intrinsics`,
    /// `--plane-filter`); optional.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geometry: Option<crate::scene::geometry::SceneGeometry>,
    /// The file these predictions were read from (not serialised; names it in errors).
    #[serde(skip)]
    pub source: Option<PathBuf>,
}

/// One predicted instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InstancePrediction {
    /// Amodal box `[x1, y1, x2, y2]` in pixels.
    #[serde(rename = "box")]
    pub bbox: [f64; 4],
    /// Detection score.
    pub score: f64,
    /// Occlusion class (`pred_occlusions == 1`).
    pub occluded: bool,
    /// Occlusion probability, if the model gives one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub occlusion_score: Option<f64>,
    pub visible_mask: RleJson,
    pub amodal_mask: RleJson,
    /// Occluded region (amodal XOR visible, empty unless `occluded`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub invisible_mask: Option<RleJson>,
}

pub use crate::structures::limits::MAX_IMAGE_PIXELS;

/// Encodes a mask as compressed RLE.
pub fn encode_mask(m: &BinMask) -> RleJson {
    // A row-major 0/1 buffer always has the right length.
    Rle::encode(&m.to_full(), m.height, m.width).map(|r| r.to_json()).unwrap_or(RleJson { size: [m.height, m.width], counts: String::new() })
}

/// Decodes an RLE of the expected size.
pub fn decode_mask(j: &RleJson, height: usize, width: usize, what: &str) -> Result<BinMask> {
    if j.size != [height, width] {
        bail!("{what}: mask size {:?} differs from the image size [{height}, {width}]", j.size);
    }
    let rle = Rle::from_json(j).with_context(|| format!("{what}: bad RLE counts"))?;
    Ok(BinMask::from_rle(&rle))
}

/// Where the predictions of the image with `key` live below `dir`.
pub fn prediction_path(dir: &Path, key: &str) -> PathBuf {
    dir.join(format!("{key}.json"))
}

impl ImagePredictions {
    pub fn read(path: &Path) -> Result<ImagePredictions> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read predictions {}", path.display()))?;
        let mut p: ImagePredictions = serde_json::from_str(&text).with_context(|| format!("{} is not a valid predictions file", path.display()))?;
        p.source = Some(path.to_path_buf());
        if p.height.checked_mul(p.width).is_none_or(|n| n > MAX_IMAGE_PIXELS) {
            bail!("{}: image size {}x{} (HxW) is implausibly large (more than {MAX_IMAGE_PIXELS} pixels)", path.display(), p.height, p.width);
        }
        for (i, inst) in p.instances.iter().enumerate() {
            if !inst.score.is_finite() {
                bail!("{}: instance {i} has a non-finite score", path.display());
            }
        }
        Ok(p)
    }

    /// Writes the file atomically (creating its folder).
    pub fn write(&self, path: &Path) -> Result<()> {
        crate::util::atomic::write_atomic(path, self.to_json_string()?.as_bytes())
    }

    /// The file's text exactly as [`write`](Self::write) writes it (one line, no newline).
    pub fn to_json_string(&self) -> Result<String> {
        Ok(serde_json::to_string(self)?)
    }

    /// The instances with `score > score_thresh` (detectron2's test filter), in descending score
    /// order.
    pub fn sorted_instances(&self, score_thresh: Option<f64>) -> Vec<&InstancePrediction> {
        let mut v: Vec<&InstancePrediction> = self.instances.iter().filter(|i| score_thresh.map_or(true, |t| i.score > t)).collect();
        v.sort_by(|a, b| b.score.partial_cmp(&a.score).unwrap_or(std::cmp::Ordering::Equal));
        v
    }

    /// How errors name these predictions: the source file, else `fallback`.
    pub fn describe(&self, fallback: &str) -> String {
        self.source.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| fallback.to_string())
    }
}
