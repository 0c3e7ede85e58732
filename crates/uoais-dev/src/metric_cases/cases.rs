//! Metric cases in the layout of the golden `metrics/cases` and `metrics/extra` folders
//! (fixtures README §2): one image per folder, with its GT, its predictions and `meta.json`.

use uoais::eval::aggregate::{AmodalSum, VisibleSum};
use uoais::eval::amodal::{amodal_metrics, eval_amodal_occlusion, AmodalOcclusionResult, AmodalResult};
use uoais::eval::image::{ImagePred, PredInstance};
use uoais::data::ground_truth::ImageGt;
use uoais::eval::json::{num, pairs, plain, prf_json};
use uoais::structures::bin_mask::{BinMask, LabelMap};
use uoais::data::png::{read_label_sized, read_mask_sized};
use uoais::eval::quirks::Quirks;
use uoais::eval::visible::{eval_visible, paint_prediction, VisibleResult};
use uoais::data::ocid::{ocid_background_labels, remove_labels};
use anyhow::{bail, Context, Result};
use serde::Deserialize;
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Deserialize)]
pub struct CaseMeta {
    #[serde(default)]
    pub case: Option<String>,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub tags: Vec<String>,
    pub height: usize,
    pub width: usize,
    pub num_pred: usize,
    pub pred_amodal_files: Vec<String>,
    /// `floor` or `table`: which labels the OCID evaluation treats as background.
    pub ocid_scene: String,
}

/// One case, loaded.
#[derive(Debug, Clone)]
pub struct Case {
    pub name: String,
    pub meta: CaseMeta,
    pub gt: ImageGt,
    pub pred: ImagePred,
}

impl Case {
    pub fn ocid_table(&self) -> bool {
        self.meta.ocid_scene == "table"
    }
}

/// The case folders below `dir` (sub-folders holding a `meta.json`), sorted by name.
pub fn list_cases(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("cannot list case folder {}", dir.display()))? {
        let p = e?.path();
        if p.join("meta.json").is_file() {
            v.push(p);
        }
    }
    v.sort();
    Ok(v)
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not valid", path.display()))
}

/// `<id>.png` files of a folder in the official (sorted path) order; a missing folder is empty.
fn id_files(dir: &Path) -> Result<Vec<(u32, PathBuf)>> {
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let p = e?.path();
        if p.extension().and_then(|e| e.to_str()) != Some("png") {
            continue;
        }
        let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
        let id: u32 = stem.parse().with_context(|| format!("{}: the file name must be an object id", p.display()))?;
        v.push((id, p));
    }
    v.sort_by(|a, b| a.1.cmp(&b.1));
    Ok(v)
}

/// Loads a case folder.
pub fn read_case(dir: &Path) -> Result<Case> {
    let meta: CaseMeta = read_json(&dir.join("meta.json"))?;
    let (h, w) = (meta.height, meta.width);
    let name = dir.file_name().and_then(|s| s.to_str()).unwrap_or("case").to_string();

    let visible = read_label_sized(&dir.join("gt_visible.png"), h, w)?;
    let mut amodal = Vec::new();
    for (id, p) in id_files(&dir.join("gt_amodal"))? {
        amodal.push((id, read_mask_sized(&p, h, w)?));
    }
    let flags_path = dir.join("gt_occluded.json");
    let flags: BTreeMap<String, bool> = if flags_path.is_file() { read_json(&flags_path)? } else { BTreeMap::new() };
    let mut occluded = Vec::new();
    for (id, p) in id_files(&dir.join("gt_invisible"))? {
        if flags.get(&id.to_string()).copied().unwrap_or(true) {
            occluded.push((id, read_mask_sized(&p, h, w)?));
        }
    }
    for (id, flag) in &flags {
        if *flag && !occluded.iter().any(|(i, _)| i.to_string() == *id) {
            bail!("{}: object {id} is marked occluded but gt_invisible/{id}.png is missing", flags_path.display());
        }
    }

    if meta.pred_amodal_files.len() != meta.num_pred {
        bail!("{}: num_pred {} but {} pred_amodal_files", dir.join("meta.json").display(), meta.num_pred, meta.pred_amodal_files.len());
    }
    let pv_path = dir.join("pred_visible.png");
    let pred_visible = if pv_path.is_file() { read_label_sized(&pv_path, h, w)? } else { LabelMap::zeros(h, w) };
    let mut vis_masks: BTreeMap<u32, BinMask> = pred_visible.objects().into_iter().collect();
    if let Some((&l, _)) = vis_masks.iter().next_back().filter(|(&l, _)| l as usize > meta.num_pred) {
        bail!("{}: label {l} but the case has {} predictions", pv_path.display(), meta.num_pred);
    }
    let occ_path = dir.join("pred_occluded.json");
    let classes: Option<Vec<u8>> = if occ_path.is_file() { read_json(&occ_path)? } else { None };
    if let Some(c) = &classes {
        if c.len() != meta.num_pred {
            bail!("{}: {} classes for {} predictions", occ_path.display(), c.len(), meta.num_pred);
        }
    }
    let mut instances = Vec::with_capacity(meta.num_pred);
    for (k, f) in meta.pred_amodal_files.iter().enumerate() {
        let amodal = read_mask_sized(&dir.join("pred_amodal").join(f), h, w)?;
        let visible = vis_masks.remove(&(k as u32 + 1)).unwrap_or_else(|| BinMask::empty(h, w));
        instances.push(PredInstance { amodal, visible, occluded: classes.as_ref().map(|c| c[k] != 0) });
    }
    Ok(Case {
        name,
        meta,
        gt: ImageGt { height: h, width: w, visible, amodal, occluded },
        pred: ImagePred { height: h, width: w, instances, foreground: None },
    })
}

/// Everything the official functions compute on one case.
#[derive(Debug, Clone)]
pub struct CaseResult {
    pub visible: VisibleResult,
    pub ocid_visible: VisibleResult,
    /// `Err` where the official amodal evaluation raises.
    pub amodal: std::result::Result<AmodalOcclusionResult, &'static str>,
    /// What `multilabel_amodal_metrics` alone returns (kept for the raising cases).
    pub amodal_function_only: AmodalResult,
}

pub fn score_case(case: &Case, quirks: Quirks) -> CaseResult {
    let pred_map = paint_prediction(&case.pred);
    let visible = eval_visible(&case.gt.visible, &pred_map, quirks);
    let ocid_gt = remove_labels(&case.gt.visible, ocid_background_labels(case.ocid_table()));
    let ocid_visible = eval_visible(&ocid_gt, &pred_map, quirks);
    let amodal = eval_amodal_occlusion(&case.gt, &case.pred, quirks);
    let kept: Vec<usize> = (0..case.pred.instances.len()).collect();
    let amodal_function_only = match &amodal {
        Ok(r) => r.amodal.clone(),
        Err(_) => amodal_metrics(&case.gt, &case.pred, &kept, quirks),
    };
    CaseResult { visible, ocid_visible, amodal, amodal_function_only }
}

fn visible_json(r: &VisibleResult) -> Map<String, Value> {
    let v = json!({
        "metrics": prf_json(&r.metrics),
        "assignments": pairs(&r.assignments),
        "miou": num(r.miou),
        "num_inst_all": r.num_inst_all,
        "num_inst_mat": r.num_inst_mat,
    });
    match v {
        Value::Object(m) => m,
        _ => Map::new(),
    }
}

/// The case's result with the keys of its `expected.json` (`runtime_warnings`, a NumPy
/// artefact, is left out).
pub fn case_json(case: &Case, r: &CaseResult) -> Value {
    let mut out = Map::new();
    out.insert("case".into(), json!(case.meta.case.clone().unwrap_or_else(|| case.name.clone())));
    out.insert("description".into(), json!(case.meta.description));
    out.insert("tags".into(), json!(case.meta.tags));
    out.insert("image_size".into(), json!({"height": case.meta.height, "width": case.meta.width}));
    out.insert("visible".into(), Value::Object(visible_json(&r.visible)));
    let mut ocid = Map::new();
    ocid.insert("scene".into(), json!(case.meta.ocid_scene));
    ocid.extend(visible_json(&r.ocid_visible));
    out.insert("ocid_visible".into(), Value::Object(ocid));
    let mut debug = Map::new();
    debug.insert("visible".into(), plain(&r.visible.debug));
    match &r.amodal {
        Ok(a) => {
            out.insert(
                "amodal".into(),
                json!({
                    "metrics": prf_json(&a.amodal.metrics),
                    "assignments": pairs(&a.amodal.assignments),
                    "mask_ious": num(a.amodal.mask_ious),
                }),
            );
            let mut occ = plain(&a.occlusion);
            if let Value::Object(m) = &mut occ {
                for (k, v) in m.iter_mut() {
                    if let Some(x) = v.as_f64().filter(|_| k != "branch") {
                        *v = num(x);
                    }
                }
            }
            out.insert("occlusion".into(), occ);
            let mut cls = plain(&a.counts);
            if let (Value::Object(m), Value::Object(rates)) = (&mut cls, plain(&a.counts.rates())) {
                m.extend(rates);
            }
            out.insert("occlusion_classification".into(), cls);
            out.insert("per_image_intermediates".into(), plain(&a.intermediates));
            debug.insert("amodal".into(), plain(&a.amodal.debug));
        }
        Err(msg) => {
            out.insert("amodal".into(), json!({"official_raises": msg, "metrics_function_only": prf_json(&r.amodal_function_only.metrics)}));
            out.insert("occlusion".into(), json!({"official_raises": msg}));
            out.insert("occlusion_classification".into(), json!({"official_raises": msg}));
        }
    }
    out.insert("debug".into(), Value::Object(debug));
    Value::Object(out)
}

/// The dataset aggregate of a folder of cases, with the keys of `dataset_expected.json`
/// (plus `per_size_official_runs`: the aggregate of each image-size group, since the official
/// scripts resize every image to one size and so evaluate one size per run).
pub fn dataset_json(cases: &[Case], results: &[CaseResult]) -> Value {
    let mut out = group_json(cases.iter().zip(results).collect());
    let mut sizes: Vec<(usize, usize)> = cases.iter().map(|c| (c.meta.height, c.meta.width)).collect();
    sizes.sort();
    sizes.dedup();
    let runs: Vec<Value> = sizes
        .iter()
        .map(|&(h, w)| {
            let group: Vec<(&Case, &CaseResult)> = cases.iter().zip(results).filter(|(c, _)| (c.meta.height, c.meta.width) == (h, w)).collect();
            json!({
                "image_size": {"height": h, "width": w},
                "cases": group.iter().map(|(c, _)| c.name.clone()).collect::<Vec<_>>(),
                "aggregate": group_json(group),
            })
        })
        .collect();
    if let Value::Object(m) = &mut out {
        m.insert("per_size_official_runs".into(), Value::Array(runs));
    }
    out
}

fn group_json(group: Vec<(&Case, &CaseResult)>) -> Value {
    let (mut vis, mut ocid, mut amo) = (VisibleSum::default(), VisibleSum::default(), AmodalSum::default());
    let mut raised: Option<String> = None;
    for (c, r) in &group {
        vis.add(&r.visible);
        ocid.add(&r.ocid_visible);
        match &r.amodal {
            Ok(a) => amo.add(a),
            Err(msg) => {
                raised.get_or_insert_with(|| format!("{msg} (case {})", c.name));
            }
        }
    }
    let mut out = Map::new();
    out.insert("num_images".into(), json!(group.len()));
    out.insert("order".into(), json!(group.iter().map(|(c, _)| c.name.clone()).collect::<Vec<_>>()));
    out.insert("visible".into(), vis.to_json());
    out.insert("ocid_visible".into(), ocid.to_json());
    match raised {
        None => {
            let (a, o, c) = amo.to_json();
            out.insert("amodal".into(), a);
            out.insert("occlusion".into(), o);
            out.insert("occlusion_classification".into(), c);
        }
        Some(msg) => {
            for k in ["amodal", "occlusion", "occlusion_classification"] {
                out.insert(k.into(), json!({ "official_raises": msg }));
            }
        }
    }
    Value::Object(out)
}
