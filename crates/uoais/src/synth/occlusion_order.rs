//! The exact occlusion relations of a rendered scene ([`crate::scene::truth`] format): for every
//! hidden pixel of every annotated instance, the render's id buffer says which surface the
//! camera sees there — another instance, the support (table / bin walls) or an object too small
//! to be annotated — and each instance rendered alone gives how far behind it lies.
//!
//! Files: OSD layout `<root>/occlusion_order/<name>.json` (one [`OcclusionTruth`] per image);
//! UOAIS-Sim layout `<root>/annotations/occlusion_order_<split>.json`
//! ([`crate::scene::truth::OcclusionTruthFile`], records by `image_id`).

use super::generate::SynthSample;
use super::render::{depth_alone, id_object, ID_SUPPORT};
use crate::scene::truth::{relations_from_render, OcclusionTruth};

pub use crate::scene::truth::{uoais_sim_file, OSD_DIR};

/// The `info` block written with the relations.
pub fn info() -> serde_json::Value {
    serde_json::json!({
        "format": "uoais occlusion order",
        "version": 1,
        "relations": "occluder -> occludee: pixels of the occludee's amodal mask where the occluder is the surface seen (render id buffer); depth_gap_m = median (occludee depth alone - scene depth)",
        "indices": "instance index = position in the image's annotations (OSD: label id - 1)",
    })
}

/// The relations of one sample; instance indices follow `s.instances` (annotation order).
pub fn occlusion_truth(s: &SynthSample, image: &str) -> OcclusionTruth {
    let (w, h) = (s.render.width, s.render.height);
    let mut index_of = vec![usize::MAX; s.scene.objects.len()];
    for (i, a) in s.instances.iter().enumerate() {
        index_of[a.object] = i;
    }
    let front = |p: usize| -> Result<Option<usize>, bool> {
        let id = s.render.ids[p];
        if id == ID_SUPPORT {
            return Err(true);
        }
        match id_object(id) {
            Some(k) if k < index_of.len() && index_of[k] != usize::MAX => Ok(Some(index_of[k])),
            Some(_) => Err(false),
            None => Ok(None),
        }
    };
    let alone = |i: usize| depth_alone(&s.scene, &s.camera, s.instances[i].object);
    let objects: Vec<usize> = s.instances.iter().map(|a| a.object).collect();
    let visible: Vec<&[u8]> = s.instances.iter().map(|a| a.visible.as_slice()).collect();
    let amodal: Vec<&[u8]> = s.instances.iter().map(|a| a.amodal.as_slice()).collect();
    relations_from_render(image, h, w, &objects, &visible, &amodal, &front, &alone, &s.render.depth)
}
