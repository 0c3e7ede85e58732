//! `uoais eval --predictions` on dataset folders built from the metric cases gives the same
//! numbers as `eval-cases`: OSD-Amodal layout (visible, amodal, invisible, classification) and
//! OCID layout (visible with background-label removal).

mod common;
use common::schema as schema_common;

use uoais_dev::fixture::metrics_dir;
use image::{ImageBuffer, Luma, Rgb};
use serde_json::Value;
use std::path::Path;
use uoais_dev::metric_cases::cases::{dataset_json, list_cases, read_case, score_case, Case};
use uoais_dev::metric_cases::compare::compare_json;
use uoais::eval::dataset::{evaluate_dataset, saved_predictions, Dataset, DatasetKind, EvalOptions};
use uoais_dev::metric_cases::osd_export::write_osd_layout;
use uoais::eval::Quirks;


fn load_cases() -> Vec<Case> {
    list_cases(&metrics_dir().join("cases")).unwrap().iter().map(|p| read_case(p).unwrap()).collect()
}

fn opts() -> EvalOptions {
    EvalOptions { quirks: Quirks::Official, score_thresh: Some(0.5), progress: false }
}

fn block<'a>(v: &'a Value, k: &str) -> &'a Value {
    v.get(k).unwrap_or_else(|| panic!("report has no {k}"))
}

#[test]
fn osd_predictions_equal_eval_cases() {
    let cases = load_cases();
    let results: Vec<_> = cases.iter().map(|c| score_case(c, Quirks::Official)).collect();
    let want = dataset_json(&cases, &results);
    let tmp = tempfile::tempdir().unwrap();
    let (root, preds) = (tmp.path().join("osd"), tmp.path().join("preds"));
    write_osd_layout(&cases, 1, &root, &preds).unwrap();
    assert!(schema_common::assert_valid_predictions_below(&preds) > 0);
    let ds = Dataset::open(DatasetKind::Osd, &root, None, Quirks::Official).unwrap();
    let mut p = saved_predictions(&preds);
    let report = evaluate_dataset(&ds, &mut p, &opts()).unwrap();
    let got = report.to_json(Quirks::Official);
    assert_eq!(got["num_images"], cases.len());
    for k in ["visible", "amodal", "occlusion", "occlusion_classification"] {
        let d = compare_json(block(&want, k), block(&got, k), 0.0);
        println!("{k}: {} numbers, {} mismatches", d.numbers, d.mismatches.len());
        assert!(d.ok(), "{k}: {:?}", d.mismatches);
    }
    println!("{}", report.tables());
}

fn save_labels(labels: &[u32], h: usize, w: usize, path: &Path) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let v: Vec<u16> = labels.iter().map(|&l| l as u16).collect();
    ImageBuffer::<Luma<u16>, Vec<u16>>::from_raw(w as u32, h as u32, v).unwrap().save(path).unwrap();
}

#[test]
fn ocid_predictions_equal_eval_cases() {
    let cases = load_cases();
    let results: Vec<_> = cases.iter().map(|c| score_case(c, Quirks::Official)).collect();
    let want = dataset_json(&cases, &results);
    let tmp = tempfile::tempdir().unwrap();
    let (root, osd, preds) = (tmp.path().join("ocid"), tmp.path().join("osd"), tmp.path().join("osd_preds"));
    write_osd_layout(&cases, 1, &osd, &preds).unwrap();
    assert!(schema_common::assert_valid_predictions_below(&preds) > 0);
    for c in &cases {
        let seq = root.join("ARID20").join(&c.meta.ocid_scene).join("bottom").join("seq01");
        let (h, w) = (c.gt.height, c.gt.width);
        for d in ["rgb", "depth"] {
            std::fs::create_dir_all(seq.join(d)).unwrap();
        }
        ImageBuffer::<Rgb<u8>, Vec<u8>>::new(w as u32, h as u32).save(seq.join("rgb").join(format!("{}.png", c.name))).unwrap();
        ImageBuffer::<Luma<u16>, Vec<u16>>::new(w as u32, h as u32).save(seq.join("depth").join(format!("{}.png", c.name))).unwrap();
        save_labels(&c.gt.visible.labels, h, w, &seq.join("label").join(format!("{}.png", c.name)));
        // Same predictions, under the OCID key.
        let key = format!("ARID20/{}/bottom/seq01/{}", c.meta.ocid_scene, c.name);
        let dst = tmp.path().join("ocid_preds").join(format!("{key}.json"));
        std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
        std::fs::copy(preds.join(format!("{}.json", c.name)), dst).unwrap();
    }
    let ds = Dataset::open(DatasetKind::Ocid, &root, None, Quirks::Official).unwrap();
    let pred_dir = tmp.path().join("ocid_preds");
    let mut p = saved_predictions(&pred_dir);
    let got = evaluate_dataset(&ds, &mut p, &opts()).unwrap().to_json(Quirks::Official);
    let d = compare_json(block(&want, "ocid_visible"), block(&got, "visible"), 0.0);
    println!("ocid visible: {} numbers, {} mismatches", d.numbers, d.mismatches.len());
    assert!(d.ok(), "{:?}", d.mismatches);
}
