//! Exact occlusion relations of a synthetic scene (written by `uoais synth`, read by
//! `uoais eval-order`). Format (JSON, one record per image; docs/scene/occlusion_order.md):
//!
//! ```json
//! {
//!   "image": "synth000000",
//!   "height": 480, "width": 640,
//!   "instances": [
//!     {"index": 0, "object": 3, "visible_pixels": 5120, "amodal_pixels": 6400, "invisible_pixels": 1280,
//!      "hidden_by_support": 0, "hidden_by_unlisted": 0}
//!   ],
//!   "relations": [
//!     {"occluder": 1, "occludee": 0, "pixels": 1280, "depth_gap_m": 0.041}
//!   ]
//! }
//! ```
//!
//! * `index` is the instance's position in the image's annotations: OSD layout label id
//!   `index + 1` (and `<name>_<index + 1>.png` amodal files), UOAIS-Sim the image's
//!   `index`-th annotation in the COCO file (annotation order). `object` is the scene object.
//! * A relation `occluder → occludee` with `pixels` = the number of pixels of the occludee's
//!   amodal mask where the occluder is the surface the camera sees (the render's id buffer:
//!   the nearest surface, so exactly the occluder's visible mask ∧ the occludee's invisible
//!   region). `depth_gap_m` = median over those pixels of (occludee depth rendered alone − scene
//!   depth): how far behind the occluder the hidden part is (always > 0).
//! * Hidden pixels that no annotated object covers are counted per occludee: `hidden_by_support`
//!   (the table or the bin walls), `hidden_by_unlisted` (an object too small to be annotated).
//!
//! The relations are *direct* (front-most surface only); "A hides B" through a third object
//! in between is the transitive closure. An edge for the metrics is a relation that passes the
//! same thresholds as the predicted graph ([`OcclusionTruth::edges`]).

use super::graph::GraphOptions;

/// OSD layout: `<root>/occlusion_order/<name>.json`, one [`OcclusionTruth`] per image.
pub const OSD_DIR: &str = "occlusion_order";

/// UOAIS-Sim layout: `<root>/annotations/occlusion_order_<split>.json`, an [`OcclusionTruthFile`].
pub fn uoais_sim_file(split: &str) -> String {
    format!("occlusion_order_{split}.json")
}
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthInstance {
    pub index: usize,
    pub object: usize,
    pub visible_pixels: u64,
    pub amodal_pixels: u64,
    pub invisible_pixels: u64,
    pub hidden_by_support: u64,
    pub hidden_by_unlisted: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthRelation {
    pub occluder: usize,
    pub occludee: usize,
    pub pixels: u64,
    pub depth_gap_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OcclusionTruth {
    pub image: String,
    pub height: usize,
    pub width: usize,
    pub instances: Vec<TruthInstance>,
    pub relations: Vec<TruthRelation>,
}

/// The UOAIS-Sim layout's file: every image of a split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OcclusionTruthFile {
    /// `{"format": "uoais occlusion order", "version": 1}` and the thresholds' meaning.
    pub info: serde_json::Value,
    /// By COCO `image_id` (and `file_name` in `image`).
    pub images: Vec<OcclusionTruthImage>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OcclusionTruthImage {
    pub image_id: u64,
    #[serde(flatten)]
    pub truth: OcclusionTruth,
}

impl OcclusionTruth {
    /// The relations that count as edges under `opts` (the predicted graph's area thresholds),
    /// as `(occluder, occludee)`.
    pub fn edges(&self, opts: &GraphOptions) -> Vec<(usize, usize)> {
        self.relations
            .iter()
            .filter(|r| {
                let inv = self.instances.get(r.occludee).map_or(0, |i| i.invisible_pixels);
                r.pixels > 0 && r.pixels >= opts.min_pixels && inv > 0 && r.pixels as f64 / inv as f64 >= opts.min_fraction
            })
            .map(|r| (r.occluder, r.occludee))
            .collect()
    }
}

/// Computes the relations from a render's per-pixel front object: `front[p]` = `Some(i)` for
/// annotated instance `i`, `Err(true)` for the support (table / bin), `Err(false)` for an
/// unannotated object, `Ok(None)` nothing. `visible` / `amodal`: 0/1 row-major masks per
/// instance; `depth_alone[i]` the instance rendered alone (m, 0 = not there), `scene_depth` the
/// scene's noiseless depth.
#[allow(clippy::too_many_arguments)]
pub fn relations_from_render(
    image: &str,
    height: usize,
    width: usize,
    objects: &[usize],
    visible: &[&[u8]],
    amodal: &[&[u8]],
    front: &dyn Fn(usize) -> Result<Option<usize>, bool>,
    depth_alone: &dyn Fn(usize) -> Vec<f32>,
    scene_depth: &[f32],
) -> OcclusionTruth {
    let n = visible.len();
    let mut instances = Vec::with_capacity(n);
    let mut relations = Vec::new();
    for b in 0..n {
        let mut by: std::collections::BTreeMap<usize, Vec<f32>> = Default::default();
        let (mut support, mut unlisted, mut inv) = (0u64, 0u64, 0u64);
        let mut alone: Option<Vec<f32>> = None;
        for p in 0..height * width {
            if amodal[b][p] == 0 || visible[b][p] != 0 {
                continue;
            }
            inv += 1;
            match front(p) {
                Ok(Some(a)) if a != b => {
                    let d = alone.get_or_insert_with(|| depth_alone(b));
                    by.entry(a).or_default().push(d[p] - scene_depth[p]);
                }
                Ok(_) => {}
                Err(true) => support += 1,
                Err(false) => unlisted += 1,
            }
        }
        for (a, mut gaps) in by {
            gaps.sort_by(|x, y| x.total_cmp(y));
            let m = gaps.len();
            let med = if m % 2 == 1 { gaps[m / 2] as f64 } else { 0.5 * (gaps[m / 2 - 1] as f64 + gaps[m / 2] as f64) };
            relations.push(TruthRelation { occluder: a, occludee: b, pixels: m as u64, depth_gap_m: (med * 1e6).round() / 1e6 });
        }
        let count = |m: &[u8]| m.iter().map(|&v| (v != 0) as u64).sum::<u64>();
        instances.push(TruthInstance {
            index: b,
            object: objects[b],
            visible_pixels: count(visible[b]),
            amodal_pixels: count(amodal[b]),
            invisible_pixels: inv,
            hidden_by_support: support,
            hidden_by_unlisted: unlisted,
        });
    }
    relations.sort_by_key(|r| (r.occluder, r.occludee));
    OcclusionTruth { image: image.to_string(), height, width, instances, relations }
}
