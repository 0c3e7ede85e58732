//! Exact amodal annotations from a render: visible masks from the id buffer, amodal masks from
//! each object's silhouette rendered alone, occlusion rate and boxes.

use super::camera::Camera;
use super::render::{id_object, object_id, silhouette, Render};
use super::scene::Scene;

/// `occluded_rate ≥ 0.05` ⇒ occluded: the training label rule of the official loader
/// (TRAINING.md §2, `gt_occludeds`); OSD-style occlusion files are written by the same rule.
pub const OCCLUDED_RATE_THRESHOLD: f64 = 0.05;

pub fn is_occluded(occluded_rate: f64) -> bool {
    occluded_rate >= OCCLUDED_RATE_THRESHOLD
}

/// Ground truth of one object seen in one image. Masks are 0/1 bytes, row-major H×W.
#[derive(Debug, Clone)]
pub struct InstanceAnnotation {
    /// Index into `Scene::objects`.
    pub object: usize,
    pub visible: Vec<u8>,
    pub amodal: Vec<u8>,
    pub visible_area: u64,
    pub amodal_area: u64,
    /// 1 − visible / amodal (= |occluded| / |amodal|).
    pub occluded_rate: f64,
    /// Tight box of the amodal mask, COCO XYWH as pycocotools `toBbox` (w = x_max − x_min + 1).
    pub bbox: [f64; 4],
    /// Same for the visible mask.
    pub visible_bbox: [f64; 4],
}

impl InstanceAnnotation {
    /// Amodal and not visible: the occluded (invisible) part.
    pub fn occluded_mask(&self) -> Vec<u8> {
        self.amodal.iter().zip(&self.visible).map(|(&a, &v)| a & (v ^ 1)).collect()
    }
    pub fn is_occluded(&self) -> bool {
        is_occluded(self.occluded_rate)
    }
}

/// pycocotools `toBbox` of a row-major mask: [x_min, y_min, x_max − x_min + 1, y_max − y_min + 1],
/// all zeros for an empty mask.
pub fn coco_bbox(mask: &[u8], width: usize) -> [f64; 4] {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0usize, 0usize);
    for (i, _) in mask.iter().enumerate().filter(|(_, &m)| m != 0) {
        let (x, y) = (i % width, i / width);
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 == usize::MAX {
        return [0.0; 4];
    }
    [x0 as f64, y0 as f64, (x1 - x0 + 1) as f64, (y1 - y0 + 1) as f64]
}

/// Annotates every object with at least `min_visible` visible pixels, in object order.
pub fn annotate(scene: &Scene, cam: &Camera, render: &Render, min_visible: u64) -> Vec<InstanceAnnotation> {
    let (w, h) = (render.width, render.height);
    let n = scene.objects.len();
    // One pass over the id map: visible area and extent of every object.
    let mut area = vec![0u64; n];
    let mut ext = vec![(usize::MAX, usize::MAX, 0usize, 0usize); n];
    for (p, &id) in render.ids.iter().enumerate() {
        if let Some(k) = id_object(id).filter(|&k| k < n) {
            let (x, y) = (p % w, p / w);
            area[k] += 1;
            let e = &mut ext[k];
            *e = (e.0.min(x), e.1.min(y), e.2.max(x), e.3.max(y));
        }
    }
    let mut out = Vec::new();
    for k in 0..n {
        if area[k] < min_visible.max(1) {
            continue;
        }
        let id = object_id(k);
        let (x0, y0, x1, y1) = ext[k];
        let mut visible = vec![0u8; w * h];
        for y in y0..=y1 {
            for x in x0..=x1 {
                visible[y * w + x] = (render.ids[y * w + x] == id) as u8;
            }
        }
        let amodal = silhouette(scene, cam, k);
        let amodal_area = amodal.iter().map(|&v| v as u64).sum::<u64>();
        let occluded_rate = 1.0 - area[k] as f64 / amodal_area.max(1) as f64;
        out.push(InstanceAnnotation {
            object: k,
            bbox: coco_bbox(&amodal, w),
            visible_bbox: [x0 as f64, y0 as f64, (x1 - x0 + 1) as f64, (y1 - y0 + 1) as f64],
            visible,
            amodal,
            visible_area: area[k],
            amodal_area,
            occluded_rate,
        });
    }
    out
}
