//! The official printed tables (`eval_utils.py` layout) and the JSON report of `uoais eval`.

use super::aggregate::{AmodalSum, VisibleSum};
use super::coco::CocoStats;
use super::json::num;
use super::prf::PrfMetrics;
use super::quirks::Quirks;
use serde_json::{json, Map, Value};

const RULE: &str = "---------------------------------------------";

/// Python's `'{:.Nf}'` (NaN prints as `nan`).
fn f(v: f64, decimals: usize) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{v:.decimals$}")
    }
}

/// `Overlap P R F | Boundary P R F | %75 | mIoU` from averaged metrics (official key order).
pub fn prf_table(title: &str, mean: &[f64; 10], miou: f64, with_keys: bool) -> String {
    let pct = |k: usize| f(mean[k] * 100.0, 1);
    let mut s = format!(
        "{title}\n{RULE}\n    Overlap    |    Boundary\n  P    R    F  |   P    R    F  |  %75 | mIoU\n{} {} {} | {} {} {} | {} | {}\n{RULE}\n",
        pct(1),
        pct(2),
        pct(0),
        pct(4),
        pct(5),
        pct(3),
        pct(9),
        f(miou, 4)
    );
    if with_keys {
        let mut keys: Vec<(usize, &str)> = PrfMetrics::KEYS.iter().copied().enumerate().collect();
        keys.sort_by(|a, b| a.1.cmp(b.1));
        for (i, k) in keys {
            s += &format!("{k}: {}\n", f(mean[i], 6));
        }
    }
    s
}

/// The "Occlusion Metrics" (invisible masks) and "Occlusion Classification" tables.
pub fn occlusion_tables(a: &AmodalSum) -> String {
    let o = a.occlusion_mean();
    let pct = |v: f64| f(v * 100.0, 1);
    let r = a.counts.rates();
    format!(
        "Occlusion Metrics on OSD\n{RULE}\n    Overlap    |    Boundary\n  P    R    F  |   P    R    F  |  %75 | mIoU\n{} {} {} | {} {} {} | {} | {}\n{RULE}\n\n\
         Occlusion Classification on OSD\n{RULE}\n  P   R   F   ACC\n{} {} {} {}\n{RULE}\n",
        pct(o[1]),
        pct(o[2]),
        pct(o[3]),
        pct(o[4]),
        pct(o[5]),
        pct(o[6]),
        pct(o[7]),
        f(o[0], 4),
        f(r.occ_cls_pre, 1),
        f(r.occ_cls_rec, 1),
        f(r.occ_cls_f, 1),
        f(r.occ_cls_acc, 1)
    )
}

/// One COCO task's row (values ×100; −1 = "no GT in this range" prints as nan, as detectron2
/// prints it).
pub fn coco_row(task: &str, s: &CocoStats) -> String {
    let v: Vec<String> = s.0.iter().take(9).map(|&x| format!("{:>6}", if x < 0.0 { "nan".to_string() } else { f(x * 100.0, 3) })).collect();
    format!("{task:<15} {}", v.join(" "))
}

pub fn coco_header() -> String {
    let names: Vec<String> = CocoStats::NAMES.iter().take(9).map(|n| format!("{n:>6}")).collect();
    format!("{:<15} {}", "task", names.join(" "))
}

/// The dataset-level report of `uoais eval`.
#[derive(Debug, Clone)]
pub enum Report {
    Osd { images: Vec<String>, visible: VisibleSum, amodal: Option<AmodalSum>, per_image: Vec<Value> },
    Ocid { images: Vec<String>, visible: VisibleSum, per_image: Vec<Value> },
    Wisdom { images: usize, tasks: Vec<(String, CocoStats)> },
}

impl Report {
    /// The tables in the official order (OSD: amodal, invisible, classification, then visible).
    pub fn tables(&self) -> String {
        match self {
            Report::Osd { visible, amodal, .. } => {
                let mut s = String::new();
                if let Some(a) = amodal {
                    s += &prf_table(&format!("Amodal Metrics on OSD (for {} instances)", a.counts.num_inst_all_gt), &a.mean(), a.mask_ious(), true);
                    s += "\n";
                    s += &occlusion_tables(a);
                    s += "\n";
                }
                s + &prf_table("Visible Metrics for OSD", &visible.mean(), visible.miou(), true)
            }
            Report::Ocid { visible, .. } => prf_table("Visible Metrics for OCID", &visible.mean(), visible.miou(), true),
            Report::Wisdom { images, tasks } => {
                let mut s = format!("COCO evaluation on WISDOM ({images} images; AP/AR x100)\n{}\n", coco_header());
                for (t, st) in tasks {
                    s += &coco_row(t, st);
                    s += "\n";
                }
                s
            }
        }
    }

    pub fn to_json(&self, quirks: Quirks) -> Value {
        let mut m = Map::new();
        m.insert("quirks".into(), json!(quirks));
        match self {
            Report::Osd { images, visible, amodal, per_image } => {
                m.insert("dataset".into(), json!("osd"));
                m.insert("num_images".into(), json!(images.len()));
                m.insert("visible".into(), visible.to_json());
                if let Some(a) = amodal {
                    let (am, oc, cl) = a.to_json();
                    m.insert("amodal".into(), am);
                    m.insert("occlusion".into(), oc);
                    m.insert("occlusion_classification".into(), cl);
                }
                m.insert("per_image".into(), Value::Array(per_image.clone()));
            }
            Report::Ocid { images, visible, per_image } => {
                m.insert("dataset".into(), json!("ocid"));
                m.insert("num_images".into(), json!(images.len()));
                m.insert("visible".into(), visible.to_json());
                m.insert("per_image".into(), Value::Array(per_image.clone()));
            }
            Report::Wisdom { images, tasks } => {
                m.insert("dataset".into(), json!("wisdom"));
                m.insert("num_images".into(), json!(images));
                let t: Map<String, Value> = tasks.iter().map(|(name, s)| (name.clone(), coco_stats_json(s))).collect();
                m.insert("tasks".into(), Value::Object(t));
            }
        }
        Value::Object(m)
    }
}

/// `AP, AP50, AP75, AR@100` plus all 12 stats by name, as fractions (−1 = no GT in the range).
pub fn coco_stats_json(s: &CocoStats) -> Value {
    let mut m = Map::new();
    m.insert("AP".into(), num(s.ap()));
    m.insert("AP50".into(), num(s.ap50()));
    m.insert("AP75".into(), num(s.ap75()));
    m.insert("AR@100".into(), num(s.ar100()));
    m.insert("stats".into(), Value::Object(CocoStats::NAMES.iter().zip(s.0).map(|(k, v)| (k.to_string(), num(v))).collect()));
    m.insert("stats_list".into(), Value::Array(s.0.iter().map(|&v| num(v)).collect()));
    m.insert("summarize_text".into(), json!(s.summary_lines()));
    Value::Object(m)
}
