//! Evaluating a whole dataset: predictions come from a callback (the model, or saved files),
//! ground truth from the dataset readers, and the numbers are aggregated as the official
//! scripts aggregate them.
//!
//! The model plugs in through [`evaluate_dataset`]'s `predictor`:
//! `&mut dyn FnMut(&Sample) -> Result<ImagePredictions>` — given the colour and depth paths of
//! one image, return its predictions in the saved-predictions format
//! ([`crate::output::predictions`]), instances in descending score order. Predictions are gathered
//! image by image (the callback may hold the model), then scored in parallel.

use super::aggregate::{AmodalSum, VisibleSum};
use super::amodal::{eval_amodal_occlusion, AmodalOcclusionResult};
use crate::data::coco::{load_results, RawResult};
use super::coco::{evaluate, CocoApi, CocoGt, CocoStats, IouType};
use super::json::{pairs, plain, prf_json};
use crate::structures::bin_mask::BinMask;
use crate::output::predictions::{prediction_path, ImagePredictions};
use super::quirks::Quirks;
use super::report::Report;
use super::visible::{eval_visible, paint_prediction, VisibleResult};
use crate::data::ocid::{read_ocid, OcidSample};
use crate::data::osd::OsdDataset;
use crate::data::wisdom::WisdomDataset;
use crate::structures::rle::Rle;
use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DatasetKind {
    Osd,
    Ocid,
    Wisdom,
}

impl DatasetKind {
    pub const ALL: [DatasetKind; 3] = [DatasetKind::Osd, DatasetKind::Ocid, DatasetKind::Wisdom];

    pub fn name(self) -> &'static str {
        match self {
            DatasetKind::Osd => "osd",
            DatasetKind::Ocid => "ocid",
            DatasetKind::Wisdom => "wisdom",
        }
    }

    /// The score threshold of the official evaluation: 0.5 for OSD / OCID
    /// (`SCORE_THRESH_TEST = 0.5` in `eval_utils.py`), 0.05 for COCO evaluation.
    pub fn official_score_thresh(self) -> f64 {
        match self {
            DatasetKind::Osd | DatasetKind::Ocid => 0.5,
            DatasetKind::Wisdom => 0.05,
        }
    }
}

/// What a predictor needs to know about one image.
#[derive(Debug, Clone)]
pub struct Sample {
    /// The image's key; saved predictions live in `DIR/<key>.json`.
    pub key: String,
    pub rgb: PathBuf,
    pub depth: PathBuf,
    /// The size predictions must have (`None`: the colour image's, 480×640 for OSD / OCID).
    pub size: Option<(usize, usize)>,
}

/// An opened evaluation dataset.
#[derive(Debug, Clone)]
pub enum Dataset {
    Osd(OsdDataset),
    Ocid(Vec<OcidSample>),
    Wisdom(WisdomDataset),
}

impl Dataset {
    /// Opens `root`; `annotations` overrides WISDOM's annotation file.
    pub fn open(kind: DatasetKind, root: &Path, annotations: Option<&Path>, quirks: Quirks) -> Result<Dataset> {
        Ok(match kind {
            DatasetKind::Osd => Dataset::Osd(OsdDataset::open(root)?),
            DatasetKind::Ocid => Dataset::Ocid(read_ocid(root)?),
            DatasetKind::Wisdom => Dataset::Wisdom(WisdomDataset::open(root, annotations, coco_api(quirks))?),
        })
    }

    pub fn kind(&self) -> DatasetKind {
        match self {
            Dataset::Osd(_) => DatasetKind::Osd,
            Dataset::Ocid(_) => DatasetKind::Ocid,
            Dataset::Wisdom(_) => DatasetKind::Wisdom,
        }
    }

    pub fn samples(&self) -> Vec<Sample> {
        match self {
            Dataset::Osd(d) => d.samples.iter().map(|s| Sample { key: s.name.clone(), rgb: s.rgb.clone(), depth: s.depth.clone(), size: None }).collect(),
            Dataset::Ocid(v) => v.iter().map(|s| Sample { key: s.key.clone(), rgb: s.rgb.clone(), depth: s.depth.clone(), size: None }).collect(),
            Dataset::Wisdom(d) => d.images.iter().map(|i| Sample { key: i.key.clone(), rgb: i.rgb.clone(), depth: i.depth.clone(), size: Some((i.height, i.width)) }).collect(),
        }
    }
}

fn coco_api(quirks: Quirks) -> CocoApi {
    if quirks.official() {
        CocoApi::Uoais
    } else {
        CocoApi::Stock
    }
}

#[derive(Debug, Clone)]
pub struct EvalOptions {
    pub quirks: Quirks,
    /// Keep instances with `score > score_thresh` (`None`: keep all).
    pub score_thresh: Option<f64>,
    /// Show progress bars on stderr.
    pub progress: bool,
}

/// A predictor that reads saved predictions from `dir` ([`prediction_path`]).
pub fn saved_predictions(dir: &Path) -> impl FnMut(&Sample) -> Result<ImagePredictions> + '_ {
    move |s: &Sample| {
        let p = prediction_path(dir, &s.key);
        if !p.is_file() {
            bail!("no predictions for image {} ({} is missing)", s.rgb.display(), p.display());
        }
        ImagePredictions::read(&p)
    }
}

fn bar(n: usize, what: &str, show: bool) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(n as u64);
    if let Ok(style) = ProgressStyle::with_template("{msg:>10} [{bar:40}] {pos}/{len} {elapsed_precise} eta {eta}") {
        b.set_style(style.progress_chars("=> "));
    }
    b.set_message(what.to_string());
    b
}

/// Runs `predictor` on every image of `dataset`, scores the predictions and aggregates them.
pub fn evaluate_dataset(dataset: &Dataset, predictor: &mut dyn FnMut(&Sample) -> Result<ImagePredictions>, opts: &EvalOptions) -> Result<Report> {
    let samples = dataset.samples();
    let pb = bar(samples.len(), "predict", opts.progress);
    let mut preds = Vec::with_capacity(samples.len());
    for s in &samples {
        preds.push(predictor(s).with_context(|| format!("predicting {}", s.rgb.display()))?);
        pb.inc(1);
    }
    pb.finish_and_clear();
    match dataset {
        Dataset::Osd(d) => evaluate_osd(d, &samples, &preds, opts),
        Dataset::Ocid(v) => evaluate_ocid(v, &samples, &preds, opts),
        Dataset::Wisdom(d) => evaluate_wisdom(d, &preds, opts),
    }
}

/// Decodes one image's predictions for the OSD / OCID metrics, checking them against the size
/// of its annotation.
fn decode_predictions(s: &Sample, p: &ImagePredictions, h: usize, w: usize, opts: &EvalOptions) -> Result<super::image::ImagePred> {
    let what = p.describe(&format!("predictions of {}", s.key));
    if (p.height, p.width) != (h, w) {
        bail!("{what} are {}x{} (WxH) but the annotation of {} is {w}x{h}", p.width, p.height, s.key);
    }
    super::image::ImagePred::from_predictions(&p, opts.score_thresh, &what)
}

fn visible_image_json(key: &str, r: &VisibleResult) -> Value {
    json!({"image": key, "visible": {"metrics": prf_json(&r.metrics), "assignments": pairs(&r.assignments), "miou": super::json::num(r.miou)}})
}

fn evaluate_osd(d: &OsdDataset, samples: &[Sample], preds: &[ImagePredictions], opts: &EvalOptions) -> Result<Report> {
    if d.amodal && opts.quirks.official() && d.samples.iter().all(|s| s.occlusion.is_empty()) {
        bail!("{} holds no occlusion annotation: the official evaluation asserts at least one", d.root.join("occlusion_annotation").display());
    }
    let pb = bar(samples.len(), "score", opts.progress);
    let scored: Vec<Result<(VisibleResult, Option<AmodalOcclusionResult>)>> = d
        .samples
        .par_iter()
        .zip(samples.par_iter().zip(preds.par_iter()))
        .map(|(os, (s, p))| {
            let gt = os.load_gt()?;
            let pred = decode_predictions(s, p, gt.height, gt.width, opts)?;
            let visible = eval_visible(&gt.visible, &paint_prediction(&pred), opts.quirks);
            let amodal = if d.amodal {
                match eval_amodal_occlusion(&gt, &pred, opts.quirks) {
                    Ok(r) => Some(r),
                    Err(msg) => bail!(
                        "image {} has no amodal annotation in {}: the official evaluation fails here ({msg}); \
                         use --quirks corrected to score it with the edge-case rules",
                        s.key,
                        d.root.join("amodal_annotation").display()
                    ),
                }
            } else {
                None
            };
            pb.inc(1);
            Ok((visible, amodal))
        })
        .collect();
    pb.finish_and_clear();
    let (mut vis, mut amo) = (VisibleSum::default(), AmodalSum::default());
    let mut per_image = Vec::new();
    for (s, r) in samples.iter().zip(scored) {
        let (v, a) = r?;
        vis.add(&v);
        let mut j = visible_image_json(&s.key, &v);
        if let (Some(a), Value::Object(m)) = (&a, &mut j) {
            amo.add(a);
            m.insert("amodal".into(), json!({"metrics": prf_json(&a.amodal.metrics), "assignments": pairs(&a.amodal.assignments), "mask_ious": super::json::num(a.amodal.mask_ious)}));
            m.insert("occlusion".into(), plain(&a.occlusion));
            m.insert("occlusion_classification".into(), plain(&a.counts));
        }
        per_image.push(j);
    }
    Ok(Report::Osd { images: samples.iter().map(|s| s.key.clone()).collect(), visible: vis, amodal: d.amodal.then_some(amo), per_image })
}

fn evaluate_ocid(v: &[OcidSample], samples: &[Sample], preds: &[ImagePredictions], opts: &EvalOptions) -> Result<Report> {
    let pb = bar(samples.len(), "score", opts.progress);
    let scored: Vec<Result<VisibleResult>> = v
        .par_iter()
        .zip(samples.par_iter().zip(preds.par_iter()))
        .map(|(os, (s, p))| {
            let gt = os.load_gt()?;
            let pred = decode_predictions(s, p, gt.height, gt.width, opts)?;
            let r = eval_visible(&gt, &paint_prediction(&pred), opts.quirks);
            pb.inc(1);
            Ok(r)
        })
        .collect();
    pb.finish_and_clear();
    let mut vis = VisibleSum::default();
    let mut per_image = Vec::new();
    for (s, r) in samples.iter().zip(scored) {
        let r = r?;
        vis.add(&r);
        per_image.push(visible_image_json(&s.key, &r));
    }
    Ok(Report::Ocid { images: samples.iter().map(|s| s.key.clone()).collect(), visible: vis, per_image })
}

/// The COCO result lists of one image (DATA.md §7): amodal, visible, occlusion (occluded
/// instances only, the occluded XOR mask) and box results.
struct ImageResults {
    amodal: Vec<RawResult>,
    visible: Vec<RawResult>,
    occlusion: Vec<RawResult>,
    bbox: Vec<RawResult>,
}

fn image_results(image_id: i64, category_id: i64, p: &ImagePredictions, opts: &EvalOptions, what: &str) -> Result<ImageResults> {
    let mut out = ImageResults { amodal: vec![], visible: vec![], occlusion: vec![], bbox: vec![] };
    let rle = |j: &crate::structures::rle::RleJson, name: &str, i: usize| -> Result<Rle> {
        if j.size != [p.height, p.width] {
            bail!("{what}: instance {i} {name} has size {:?}, not [{}, {}]", j.size, p.height, p.width);
        }
        Rle::from_json(j).with_context(|| format!("{what}: instance {i} {name}: bad RLE counts"))
    };
    for (i, inst) in p.sorted_instances(opts.score_thresh).into_iter().enumerate() {
        let amodal = rle(&inst.amodal_mask, "amodal_mask", i)?;
        let visible = rle(&inst.visible_mask, "visible_mask", i)?;
        let result = |m: Rle| RawResult { image_id, category_id, score: inst.score, area: Some(m.area() as f64), bbox: None, mask: Some(m) };
        let b = inst.bbox;
        out.bbox.push(RawResult { image_id, category_id, score: inst.score, area: Some(amodal.area() as f64), bbox: Some([b[0], b[1], b[2] - b[0], b[3] - b[1]]), mask: None });
        if inst.occluded {
            let occ = match &inst.invisible_mask {
                Some(j) => rle(j, "invisible_mask", i)?,
                None => {
                    let (a, v) = (BinMask::from_rle(&amodal), BinMask::from_rle(&visible));
                    let x = a.xor(&v);
                    Rle::encode(&x.to_full(), x.height, x.width).map_err(|e| anyhow::anyhow!("{e}"))?
                }
            };
            out.occlusion.push(result(occ));
        }
        out.amodal.push(result(amodal));
        out.visible.push(result(visible));
    }
    Ok(out)
}

fn evaluate_wisdom(d: &WisdomDataset, preds: &[ImagePredictions], opts: &EvalOptions) -> Result<Report> {
    let api = coco_api(opts.quirks);
    let category = d.amodal.category_ids.first().copied().unwrap_or(1);
    let (mut am, mut vi, mut oc, mut bb) = (vec![], vec![], vec![], vec![]);
    for (im, p) in d.images.iter().zip(preds) {
        if (p.height, p.width) != (im.height, im.width) {
            bail!("predictions for {} are {}x{} (WxH) but {} says {}x{}", im.key, p.width, p.height, d.annotations.display(), im.width, im.height);
        }
        let r = image_results(im.id, category, p, opts, &p.describe(&format!("predictions of {}", im.key)))?;
        am.extend(r.amodal);
        vi.extend(r.visible);
        oc.extend(r.occlusion);
        bb.extend(r.bbox);
    }
    let run = |gt: &CocoGt, raw: Vec<RawResult>, iou: IouType| -> Result<CocoStats> {
        if raw.is_empty() {
            return Ok(CocoStats([-1.0; 12]));
        }
        Ok(evaluate(gt, &load_results(gt, raw, api)?, iou, api))
    };
    if !am.is_empty() && oc.is_empty() {
        tracing::warn!("no instance is predicted occluded: the official evaluation aborts here; occlusion_segm is reported as -1");
    }
    let tasks = vec![
        ("amodal_segm".to_string(), run(&d.amodal, am, IouType::Segm)?),
        ("bbox".to_string(), run(&d.amodal, bb, IouType::Bbox)?),
        ("occlusion_segm".to_string(), run(&d.occlusion, oc, IouType::Segm)?),
        ("visible_segm".to_string(), run(&d.visible, vi, IouType::Segm)?),
    ];
    Ok(Report::Wisdom { images: d.images.len(), tasks })
}
