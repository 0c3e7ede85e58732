//! `uoais eval`, `uoais eval-cases`, `uoais eval-coco`.

use anyhow::{bail, Context, Result};
use rayon::prelude::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use uoais_dev::metric_cases::cases::{case_json, dataset_json, list_cases, read_case, score_case, Case};
use uoais::data::coco::{load_results, read_results};
use uoais::eval::coco::{evaluate, CocoApi, CocoGt, IouType};
use uoais_dev::metric_cases::compare::compare_json;
use uoais::eval::dataset::{evaluate_dataset, saved_predictions, Dataset, DatasetKind, EvalOptions, Sample};
use uoais::eval::report::coco_stats_json;
use super::common::choices;
use uoais::eval::Quirks;
use uoais::eval::model_predictor::ModelEvaluator;
use uoais::preprocess::DepthOptions;
use uoais::util::atomic::write_atomic;

use super::common::{ModelSource, RunArgs};
use uoais::cgnet::Foreground;
use candle_core::Device;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Which dataset layout `--root` holds.
    #[arg(long, value_parser = choices(&DatasetKind::ALL, DatasetKind::name))]
    pub dataset: DatasetKind,
    /// Dataset folder (OSD: image_color/, disparity/, annotation/, amodal_annotation/, …).
    #[arg(long)]
    pub root: PathBuf,
    /// Score saved predictions: `DIR/<image key>.json` in the format of
    /// docs/schema/predictions.schema.json (what `infer` and `eval --save-predictions` write).
    #[arg(long, conflicts_with = "weights")]
    pub predictions: Option<PathBuf>,
    /// Run the model with these weights (`model_final.pth` or `.safetensors`; the official
    /// checkpoints: see `uoais infer --help`). Without --weights and --predictions the shipped
    /// model runs (docs/models/README.md).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Model config for `--weights` (default `rgbd`): preset `rgbd` or `depth` (the official
    /// configs), `tiny_rgbd` / `tiny_depth` (test models), or a YAML file.
    #[arg(long, conflicts_with = "predictions")]
    pub config: Option<String>,
    /// ROI NMS IoU threshold of the model (the official evaluation: 0.5).
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.5)]
    pub nms_thresh: f32,
    /// CG-Net foreground-filter weights (`--use-cgnet` of the official scripts).
    #[arg(long)]
    pub cgnet: Option<PathBuf>,
    /// With `--weights`: also save the predictions (`DIR/<image key>.json`, with the CG-Net
    /// foreground when `--cgnet` is given) for `--predictions DIR`.
    #[arg(long)]
    pub save_predictions: Option<PathBuf>,
    /// With `--weights`: use the depth files as millimetres even where their statistics say they
    /// cannot be (see `infer --accept-depth`).
    #[arg(long)]
    pub accept_depth: bool,
    #[command(flatten)]
    pub run: RunArgs,
    /// With the model: camera intrinsics of the evaluation frames, `fx,fy,cx,cy` (pixels) or a
    /// JSON file in the ROS `CameraInfo` layout, for --plane-filter.
    #[arg(long, conflicts_with = "predictions")]
    pub intrinsics: Option<String>,
    /// With the model: the ROS node's table-plane filter before scoring (as `infer
    /// --plane-filter`: RANSAC plane of each frame's depth, instances lying mostly on it dropped).
    #[arg(long, requires = "intrinsics")]
    pub plane_filter: bool,
    /// Seed of the plane filter's RANSAC.
    #[arg(long, default_value_t = 0)]
    pub plane_seed: u64,
    /// RANSAC iterations of the plane filter (the ROS node: 10).
    #[arg(long, default_value_t = 10)]
    pub plane_iterations: usize,
    /// WISDOM annotation file (default `<root>/annotations/coco_anns_wisdom_test.json`).
    #[arg(long)]
    pub annotations: Option<PathBuf>,
    /// JSON report (default `uoais_eval_<dataset>.json`), written atomically.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Reproduce the official code's bugs (`official`, default) or fix them (`corrected`).
    #[arg(long, value_parser = choices(&Quirks::ALL, Quirks::name), default_value = "official")]
    pub quirks: Quirks,
    /// Keep instances with score > this (default: 0.5 for OSD/OCID, 0.05 for WISDOM, as the
    /// official evaluation's model); negative keeps everything.
    #[arg(long, allow_negative_numbers = true)]
    pub score_thresh: Option<f64>,
    /// No progress bars.
    #[arg(long)]
    pub no_progress: bool,
}

#[derive(clap::Args, Debug)]
pub struct CasesArgs {
    /// A folder of cases (sub-folders with meta.json), or a folder of such folders
    /// (e.g. golden/metrics with cases/, extra/, coco/).
    pub dir: PathBuf,
    /// Output folder: `<group>/<case>.json` and `<group>/dataset.json`.
    #[arg(long, default_value = "eval_cases_out")]
    pub out: PathBuf,
    /// Reproduce the official code's bugs (`official`, default) or fix them (`corrected`).
    #[arg(long, value_parser = choices(&Quirks::ALL, Quirks::name), default_value = "official")]
    pub quirks: Quirks,
}

#[derive(clap::Args, Debug)]
pub struct CocoArgs {
    /// COCO ground truth JSON.
    #[arg(long)]
    pub gt: PathBuf,
    /// COCO result list JSON.
    #[arg(long)]
    pub dt: PathBuf,
    /// Where to write AP, AP50, AP75, AR@100 and all 12 stats.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Box IoU instead of mask IoU.
    #[arg(long)]
    pub bbox: bool,
    /// The UOAIS repository's modified COCO API (only images with detections, GT area ×
    /// occluded_rate, result area as given) instead of stock pycocotools.
    #[arg(long)]
    pub uoais_api: bool,
}

fn write_json(path: &Path, v: &Value) -> Result<()> {
    let text = serde_json::to_string_pretty(v)?;
    write_atomic(path, text.as_bytes())
}

/// The model as a predictor: SCORE_THRESH_TEST = the evaluation's score threshold, NMS
/// `--nms-thresh`, results at the sample's evaluation size.
fn model_evaluator(a: &Args, model: &ModelSource, score_thresh: Option<f64>, device: &Device) -> Result<ModelEvaluator> {
    let (_, predictor) = model.load(score_thresh.unwrap_or(0.0) as f32, a.nms_thresh, device)?;
    let cgnet = a.cgnet.as_deref().map(|p| Foreground::load(p, device)).transpose()?;
    let depth_opts = DepthOptions { accept_implausible: a.accept_depth, ..DepthOptions::default() };
    let mut evaluator = ModelEvaluator::new(a.dataset, predictor, cgnet, a.save_predictions.clone())?.with_depth_options(depth_opts);
    if a.plane_filter {
        let k = uoais::scene::Intrinsics::from_arg(a.intrinsics.as_deref().context("--plane-filter needs --intrinsics")?)?;
        let opts = uoais::scene::PlaneOptions { seed: a.plane_seed, iterations: a.plane_iterations, ..Default::default() };
        evaluator = evaluator.with_plane_filter(k, opts);
    }
    Ok(evaluator)
}

pub fn run(a: Args) -> Result<()> {
    if a.predictions.is_some() && (a.cgnet.is_some() || a.save_predictions.is_some()) {
        bail!(
            "--cgnet and --save-predictions need the model (--weights), not --predictions; saved predictions carry \
             the CG-Net foreground when `eval --weights --cgnet --save-predictions` wrote them"
        );
    }
    let model = match &a.predictions {
        Some(_) => None,
        None => Some(ModelSource::from_args(a.config.as_deref(), a.weights.as_deref())?),
    };
    let thresh = a.score_thresh.unwrap_or(a.dataset.official_score_thresh());
    if thresh.is_nan() || thresh > 1.0 {
        bail!("--score-thresh {thresh}: scores are probabilities, give a value <= 1 (negative keeps everything)");
    }
    let device = if model.is_some() { Some(a.run.setup()?) } else { None };
    let dataset = Dataset::open(a.dataset, &a.root, a.annotations.as_deref(), a.quirks)?;
    if let Some(dir) = a.predictions.as_ref().filter(|d| !d.is_dir()) {
        bail!("predictions folder {} does not exist (expected <image key>.json files, docs/schema/predictions.schema.json)", dir.display());
    }
    let opts = EvalOptions { quirks: a.quirks, score_thresh: (thresh >= 0.0).then_some(thresh), progress: !a.no_progress };
    let report = match (&a.predictions, &model) {
        (Some(dir), _) => {
            let mut p = saved_predictions(dir);
            evaluate_dataset(&dataset, &mut p, &opts)?
        }
        (None, Some(source)) => {
            let device = device.context("internal: no device for the model")?;
            if let Some(line) = source.announcement() {
                eprintln!("{line}");
            }
            let evaluator = model_evaluator(&a, source, opts.score_thresh, &device)?;
            evaluate_dataset(&dataset, &mut |s: &Sample| evaluator.predict(s), &opts)?
        }
        (None, None) => bail!("internal: neither predictions nor a model"),
    };
    println!("{}", report.tables());
    let name = a.dataset.name();
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from(format!("uoais_eval_{name}.json")));
    let mut json = report.to_json(a.quirks);
    if let Value::Object(m) = &mut json {
        m.insert("root".into(), Value::String(a.root.display().to_string()));
        m.insert("score_thresh".into(), serde_json::json!(opts.score_thresh));
        if let Some(source) = &model {
            let weights = match source {
                ModelSource::Files { weights, .. } => weights.display().to_string(),
                ModelSource::Shipped(m) => m.weights_label(),
            };
            let model = serde_json::json!({
                "weights": weights,
                "config": source.config_name(),
                "nms_thresh": a.nms_thresh,
                "cgnet": a.cgnet.as_ref().map(|p| p.display().to_string()),
                "plane_filter": a.plane_filter.then(|| serde_json::json!({ "intrinsics": a.intrinsics, "seed": a.plane_seed, "iterations": a.plane_iterations })),
            });
            m.insert("model".into(), model);
        }
    }
    write_json(&out, &json)?;
    println!("report written to {}", out.display());
    Ok(())
}

/// The groups of `dir`: `(name, folder)` of every folder of metric or COCO cases.
fn groups(dir: &Path) -> Result<Vec<(String, PathBuf)>> {
    let is_group = |d: &Path| -> Result<bool> { Ok(!list_cases(d)?.is_empty() || !coco_cases(d)?.is_empty()) };
    let name = |d: &Path| d.file_name().and_then(|s| s.to_str()).unwrap_or("cases").to_string();
    if is_group(dir)? {
        return Ok(vec![(name(dir), dir.to_path_buf())]);
    }
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let p = e?.path();
        if p.is_dir() && is_group(&p)? {
            v.push((name(&p), p));
        }
    }
    v.sort();
    if v.is_empty() {
        bail!("{} holds no metric cases (folders with meta.json) and no COCO cases (gt.json + dets.json)", dir.display());
    }
    Ok(v)
}

fn coco_cases(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let p = e?.path();
        if p.join("gt.json").is_file() && p.join("dets.json").is_file() {
            v.push(p);
        }
    }
    v.sort();
    Ok(v)
}

fn read_expected(path: &Path) -> Result<Option<Value>> {
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    Ok(Some(serde_json::from_str(&text).with_context(|| format!("{} is not valid JSON", path.display()))?))
}

/// Compares with an expected file when there is one; returns false on a mismatch.
fn check(what: &str, expected: Option<Value>, ours: &Value) -> bool {
    let Some(e) = expected else { return true };
    let d = compare_json(&e, ours, 1e-12);
    if d.ok() {
        println!("  {what}: matches expected ({} numbers, max rel diff {:.1e})", d.numbers, d.max_rel);
    } else {
        println!("  {what}: {} MISMATCHES", d.mismatches.len());
        for m in d.mismatches.iter().take(10) {
            println!("      {m}");
        }
    }
    d.ok()
}

pub fn run_cases(a: CasesArgs) -> Result<()> {
    let mut failed = 0usize;
    for (group, dir) in groups(&a.dir)? {
        let out = a.out.join(&group);
        let metric = list_cases(&dir)?;
        if !metric.is_empty() {
            let cases: Vec<Case> = metric.par_iter().map(|p| read_case(p)).collect::<Result<_>>()?;
            let results: Vec<_> = cases.par_iter().map(|c| score_case(c, a.quirks)).collect();
            println!("{group}: {} cases", cases.len());
            for (c, r) in cases.iter().zip(&results) {
                let j = case_json(c, r);
                write_json(&out.join(format!("{}.json", c.name)), &j)?;
                failed += !check(&c.name, read_expected(&dir.join(&c.name).join("expected.json"))?, &j) as usize;
            }
            let agg = dataset_json(&cases, &results);
            write_json(&out.join("dataset.json"), &agg)?;
            let mut expected = read_expected(&dir.join("dataset_expected.json"))?;
            if expected.is_none() && group == "cases" {
                expected = read_expected(&dir.join("..").join("dataset_expected.json"))?;
            }
            failed += !check("dataset aggregate", expected, &agg) as usize;
            print_case_tables(&agg);
        }
        let coco = coco_cases(&dir)?;
        if !coco.is_empty() {
            println!("{group}: {} COCO cases", coco.len());
            for p in coco {
                let name = p.file_name().and_then(|s| s.to_str()).unwrap_or("coco").to_string();
                let gt = CocoGt::from_file(&p.join("gt.json"), "segmentation", CocoApi::Stock, &|_| true)?;
                let dets = load_results(&gt, read_results(&p.join("dets.json"))?, CocoApi::Stock).with_context(|| format!("in {}", p.join("dets.json").display()))?;
                let s = evaluate(&gt, &dets, IouType::Segm, CocoApi::Stock);
                let mut j = coco_stats_json(&s);
                if let Value::Object(m) = &mut j {
                    m.insert("case".into(), Value::String(name.clone()));
                    m.insert("num_images".into(), gt.images.len().into());
                    m.insert("num_gt".into(), gt.annotations.len().into());
                    m.insert("num_dets".into(), dets.len().into());
                }
                write_json(&out.join(format!("{name}.json")), &j)?;
                println!("  {name}: AP {:.4} AP50 {:.4} AP75 {:.4} AR@100 {:.4}", s.ap(), s.ap50(), s.ap75(), s.ar100());
                failed += !check(&name, read_expected(&p.join("expected.json"))?, &j) as usize;
            }
        }
    }
    println!("results written to {}", a.out.display());
    if failed > 0 {
        bail!("{failed} result(s) differ from their expected.json");
    }
    Ok(())
}

fn print_case_tables(agg: &Value) {
    let mean = |block: &Value| -> Option<[f64; 10]> {
        let r = block.get("result")?;
        let mut v = [0.0; 10];
        for (i, k) in uoais::eval::prf::PrfMetrics::KEYS.iter().enumerate() {
            v[i] = uoais::eval::json::as_f64(r.get(*k)?)?;
        }
        Some(v)
    };
    let num = |v: Option<&Value>| v.and_then(uoais::eval::json::as_f64).unwrap_or(f64::NAN);
    if let Some(m) = mean(&agg["amodal"]) {
        print!("{}", uoais::eval::report::prf_table("Amodal Metrics", &m, num(agg["amodal"].get("mask_ious")), false));
    }
    if let Some(m) = mean(&agg["visible"]) {
        print!("{}", uoais::eval::report::prf_table("Visible Metrics", &m, num(agg["visible"].get("miou")), false));
    }
}

pub fn run_coco(a: CocoArgs) -> Result<()> {
    let api = if a.uoais_api { CocoApi::Uoais } else { CocoApi::Stock };
    let gt = CocoGt::from_file(&a.gt, "segmentation", api, &|_| true)?;
    let dets = load_results(&gt, read_results(&a.dt)?, api).with_context(|| format!("in {}", a.dt.display()))?;
    let s = evaluate(&gt, &dets, if a.bbox { IouType::Bbox } else { IouType::Segm }, api);
    for l in s.summary_lines() {
        println!("{l}");
    }
    println!("AP {:.4}  AP50 {:.4}  AP75 {:.4}  AR@100 {:.4}", s.ap(), s.ap50(), s.ap75(), s.ar100());
    if let Some(out) = &a.out {
        write_json(out, &coco_stats_json(&s))?;
        println!("written to {}", out.display());
    }
    Ok(())
}
