//! COCO ground-truth and result files as pycocotools' `COCO` / `loadRes` read them.

use crate::structures::rle::{Rle, RleJson};
use anyhow::{anyhow, bail, Context, Result};
use serde_json::Value;
use std::collections::{BTreeSet, HashSet};
use std::path::Path;

/// Which COCO API variant to reproduce.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CocoApi {
    /// Stock pycocotools (what the golden `coco/` fixtures use).
    Stock,
    /// The UOAIS repository's modified API (EVALUATION.md §8.2–8.3): GT `area` multiplied by
    /// `occluded_rate`, only images with at least one detection evaluated, result `area` taken
    /// as given.
    Uoais,
}

#[derive(Debug, Clone)]
pub struct CocoImage {
    pub id: i64,
    pub height: usize,
    pub width: usize,
    pub file_name: String,
}

/// One GT annotation, with the mask chosen for the task.
#[derive(Debug, Clone)]
pub struct GtAnn {
    pub id: i64,
    pub image_id: i64,
    pub category_id: i64,
    pub iscrowd: bool,
    pub area: f64,
    pub bbox: [f64; 4],
    pub mask: Option<Rle>,
}

#[derive(Debug, Clone)]
pub struct CocoGt {
    pub images: Vec<CocoImage>,
    pub annotations: Vec<GtAnn>,
    pub category_ids: Vec<i64>,
}

/// One detection as the evaluation uses it (after `loadRes`).
#[derive(Debug, Clone)]
pub struct Detection {
    pub id: i64,
    pub image_id: i64,
    pub category_id: i64,
    pub score: f64,
    pub area: f64,
    pub bbox: [f64; 4],
    pub mask: Option<Rle>,
}

fn read_value(path: &Path) -> Result<Value> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not valid JSON", path.display()))
}

fn int(v: &Value, what: &str) -> Result<i64> {
    v.as_i64().or_else(|| v.as_f64().filter(|f| f.fract() == 0.0).map(|f| f as i64)).ok_or_else(|| anyhow!("{what} must be an integer, found {v}"))
}

/// An image dimension: a non-negative integer (a negative one would wrap around as usize).
fn dim(v: &Value, what: &str) -> Result<usize> {
    let i = int(v, what)?;
    usize::try_from(i).map_err(|_| anyhow!("{what} must be a non-negative integer, found {v}"))
}

fn float(v: &Value, what: &str) -> Result<f64> {
    v.as_f64().ok_or_else(|| anyhow!("{what} must be a number, found {v}"))
}

fn bbox(v: &Value, what: &str) -> Result<[f64; 4]> {
    let a = v.as_array().filter(|a| a.len() == 4).ok_or_else(|| anyhow!("{what} must be [x, y, w, h], found {v}"))?;
    Ok([float(&a[0], what)?, float(&a[1], what)?, float(&a[2], what)?, float(&a[3], what)?])
}

/// A COCO segmentation: compressed (string counts) or uncompressed (list counts) RLE.
/// Polygons are refused (the UOAIS loaders cannot use them either).
pub fn parse_segmentation(v: &Value, what: &str) -> Result<Rle> {
    if v.is_array() {
        bail!("{what}: polygon segmentations are not supported, use RLE");
    }
    let size = v.get("size").ok_or_else(|| anyhow!("{what}: RLE without \"size\""))?;
    let sz = size.as_array().filter(|a| a.len() == 2).ok_or_else(|| anyhow!("{what}: \"size\" must be [h, w]"))?;
    let (h, w) = (dim(&sz[0], &format!("{what}.size[0]"))?, dim(&sz[1], &format!("{what}.size[1]"))?);
    match v.get("counts") {
        Some(Value::String(s)) => Rle::from_json(&RleJson { size: [h, w], counts: s.clone() }).map_err(|e| anyhow!("{what}: bad RLE counts: {e}")),
        Some(Value::Array(a)) => {
            let counts = a.iter().map(|c| c.as_u64().and_then(|c| u32::try_from(c).ok())).collect::<Option<Vec<u32>>>().ok_or_else(|| anyhow!("{what}: RLE counts must be non-negative integers"))?;
            Rle::from_counts(counts, h, w).map_err(|e| anyhow!("{what}: bad RLE counts: {e}"))
        }
        _ => bail!("{what}: RLE without string or list \"counts\""),
    }
}

impl CocoGt {
    /// Reads a COCO GT file; `segm_key` selects the mask (`segmentation`, or WISDOM's
    /// `visible_mask` / `occluded_mask`) and `keep` which annotations take part.
    pub fn from_file(path: &Path, segm_key: &str, api: CocoApi, keep: &dyn Fn(&Value) -> bool) -> Result<CocoGt> {
        let v = read_value(path)?;
        CocoGt::from_value(&v, segm_key, api, keep).with_context(|| format!("in {}", path.display()))
    }

    pub fn from_value(v: &Value, segm_key: &str, api: CocoApi, keep: &dyn Fn(&Value) -> bool) -> Result<CocoGt> {
        let mut images = Vec::new();
        let mut image_ids = HashSet::new();
        for (k, im) in v.get("images").and_then(Value::as_array).ok_or_else(|| anyhow!("no \"images\" list"))?.iter().enumerate() {
            let what = format!("images[{k}]");
            let id = int(im.get("id").unwrap_or(&Value::Null), &format!("{what}.id"))?;
            if !image_ids.insert(id) {
                bail!("duplicate image id {id} ({what})");
            }
            let size = |key: &str| im.get(key).map(|x| dim(x, &format!("{what}.{key}"))).transpose();
            images.push(CocoImage {
                id,
                height: size("height")?.unwrap_or(0),
                width: size("width")?.unwrap_or(0),
                file_name: im.get("file_name").and_then(Value::as_str).unwrap_or_default().to_string(),
            });
        }
        let mut category_ids: BTreeSet<i64> = BTreeSet::new();
        for (k, c) in v.get("categories").and_then(Value::as_array).map(|a| a.as_slice()).unwrap_or(&[]).iter().enumerate() {
            category_ids.insert(int(c.get("id").unwrap_or(&Value::Null), &format!("categories[{k}].id"))?);
        }
        let mut annotations = Vec::new();
        let mut ann_ids = HashSet::new();
        for (k, a) in v.get("annotations").and_then(Value::as_array).ok_or_else(|| anyhow!("no \"annotations\" list"))?.iter().enumerate() {
            let what = format!("annotations[{k}]");
            let field = |key: &str| a.get(key).ok_or_else(|| anyhow!("{what} has no \"{key}\""));
            let id = int(field("id")?, &format!("{what}.id"))?;
            if !ann_ids.insert(id) {
                bail!("duplicate annotation id {id} ({what})");
            }
            if !keep(a) {
                continue;
            }
            let image_id = int(field("image_id")?, &format!("{what}.image_id"))?;
            if !image_ids.contains(&image_id) {
                bail!("{what} refers to image id {image_id}, which is not in \"images\"");
            }
            let mask = match a.get(segm_key) {
                Some(s) => Some(parse_segmentation(s, &format!("{what}.{segm_key}"))?),
                None => None,
            };
            let mut area = match a.get("area") {
                Some(x) => float(x, &format!("{what}.area"))?,
                None => mask.as_ref().map(|m| m.area() as f64).unwrap_or(0.0),
            };
            if api == CocoApi::Uoais {
                if let Some(r) = a.get("occluded_rate") {
                    area *= float(r, &format!("{what}.occluded_rate"))?;
                }
            }
            let bbox = match a.get("bbox") {
                Some(b) => bbox(b, &format!("{what}.bbox"))?,
                None => mask.as_ref().map(|m| m.to_bbox()).unwrap_or([0.0; 4]),
            };
            annotations.push(GtAnn {
                id,
                image_id,
                category_id: a.get("category_id").map(|c| int(c, &format!("{what}.category_id"))).transpose()?.unwrap_or(1),
                iscrowd: a.get("iscrowd").and_then(Value::as_i64).unwrap_or(0) != 0,
                area,
                bbox,
                mask,
            });
        }
        if category_ids.is_empty() {
            category_ids.extend(annotations.iter().map(|a| a.category_id));
        }
        Ok(CocoGt { images, annotations, category_ids: category_ids.into_iter().collect() })
    }

    pub fn image(&self, id: i64) -> Option<&CocoImage> {
        self.images.iter().find(|i| i.id == id)
    }
}

/// A raw result entry (`{"image_id", "category_id", "score", "segmentation"?, "bbox"?, "area"?}`).
#[derive(Debug, Clone)]
pub struct RawResult {
    pub image_id: i64,
    pub category_id: i64,
    pub score: f64,
    pub mask: Option<Rle>,
    pub bbox: Option<[f64; 4]>,
    pub area: Option<f64>,
}

/// Reads a COCO result list.
pub fn read_results(path: &Path) -> Result<Vec<RawResult>> {
    let v = read_value(path)?;
    let list = v.as_array().ok_or_else(|| anyhow!("{}: a COCO result file must be a JSON list", path.display()))?;
    list.iter()
        .enumerate()
        .map(|(k, r)| {
            let what = format!("{}: result [{k}]", path.display());
            let get = |key: &str| r.get(key).ok_or_else(|| anyhow!("{what} has no \"{key}\""));
            Ok(RawResult {
                image_id: int(get("image_id")?, &format!("{what}.image_id"))?,
                category_id: r.get("category_id").map(|c| int(c, &format!("{what}.category_id"))).transpose()?.unwrap_or(1),
                score: float(get("score")?, &format!("{what}.score"))?,
                mask: r.get("segmentation").map(|s| parse_segmentation(s, &format!("{what}.segmentation"))).transpose()?,
                bbox: r.get("bbox").map(|b| bbox(b, &format!("{what}.bbox"))).transpose()?,
                area: r.get("area").map(|a| float(a, &format!("{what}.area"))).transpose()?,
            })
        })
        .collect()
}

/// `COCO.loadRes`: ids 1.. in list order, `iscrowd` 0; segmentation results get their area from
/// the mask (stock) and their box from the mask when none is given; box-only results get area
/// w·h. Results must refer to images of the GT.
pub fn load_results(gt: &CocoGt, raw: Vec<RawResult>, api: CocoApi) -> Result<Vec<Detection>> {
    let ids: HashSet<i64> = gt.images.iter().map(|i| i.id).collect();
    let segm_results = raw.first().map(|r| r.mask.is_some()).unwrap_or(false);
    raw.into_iter()
        .enumerate()
        .map(|(k, r)| {
            if !ids.contains(&r.image_id) {
                bail!("result [{k}] refers to image id {}, which is not in the ground truth", r.image_id);
            }
            let (area, bbox) = if segm_results {
                let m = r.mask.as_ref().ok_or_else(|| anyhow!("result [{k}] has no segmentation (the first result has one)"))?;
                let area = match (api, r.area) {
                    (CocoApi::Uoais, Some(a)) => a,
                    _ => m.area() as f64,
                };
                (area, r.bbox.unwrap_or_else(|| m.to_bbox()))
            } else {
                let b = r.bbox.ok_or_else(|| anyhow!("result [{k}] has neither segmentation nor bbox"))?;
                let area = match (api, r.area) {
                    (CocoApi::Uoais, Some(a)) => a,
                    _ => b[2] * b[3],
                };
                (area, b)
            };
            Ok(Detection { id: k as i64 + 1, image_id: r.image_id, category_id: r.category_id, score: r.score, area, bbox, mask: r.mask })
        })
        .collect()
}
