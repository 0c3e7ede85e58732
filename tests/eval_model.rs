//! `uoais eval --weights` runs the model over a dataset end to end: on a 2-image synthetic
//! OSD-Amodal folder (`uoais synth --layout osd`) with the tiny model, it writes the JSON report;
//! the saved predictions score to the same report through `--predictions`; `--cgnet` saves the
//! foreground with the predictions.

mod common;
use common::cli::{s, uoais};
use common::schema as schema_common;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Output;
use uoais::output::predictions::ImagePredictions;
use uoais_dev::fixture::test_fixture_dir;

fn ok(out: &Output) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && !err.contains("panicked"), "command failed: {err}");
}

fn synth_osd(root: &Path) {
    ok(&uoais(&["synth", "--layout", "osd", "--num", "2", "--width", "640", "--height", "480", "--objects", "3..6", "--seed", "7", "--quiet", "--out", s(root)]));
}

fn read_report(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// `eval --dataset osd` with the tiny model on `root`, plus `extra`.
fn eval_model(root: &Path, report: &Path, extra: &[&str]) -> Output {
    let t = test_fixture_dir("tiny_rgbd");
    let (config, weights) = (t.join("config.yaml"), t.join("model_final.pth"));
    let mut args = vec!["eval", "--dataset", "osd", "--root", s(root), "--config", s(&config), "--weights", s(&weights)];
    args.extend_from_slice(&["--threads", "2", "--no-progress", "--score-thresh", "0", "--out", s(report)]);
    args.extend_from_slice(extra);
    uoais(&args)
}

fn without(mut v: Value, keys: &[&str]) -> Value {
    if let Value::Object(m) = &mut v {
        for k in keys {
            m.remove(*k);
        }
    }
    v
}

#[test]
fn eval_with_weights_runs_the_model_end_to_end() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("osd");
    synth_osd(&root);
    let (report_path, preds) = (tmp.path().join("report.json"), tmp.path().join("preds"));
    let out = eval_model(&root, &report_path, &["--save-predictions", s(&preds)]);
    ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("Visible Metrics") || stdout.contains("Overlap"), "tables printed: {stdout}");

    schema_common::assert_valid_report(&report_path);
    let report = read_report(&report_path);
    // The schema can fail: a report without the visible results, or with a dataset it lacks.
    let mut broken = report.clone();
    broken["visible"].as_object_mut().unwrap().remove("result");
    assert!(!schema_common::report_violations(&broken).is_empty());
    broken = report.clone();
    broken["dataset"] = "coco".into();
    assert!(!schema_common::report_violations(&broken).is_empty());
    for key in ["dataset", "num_images", "visible", "amodal", "occlusion", "occlusion_classification", "per_image", "quirks", "root", "score_thresh", "model"] {
        assert!(report.get(key).is_some(), "report lacks {key}: {report}");
    }
    assert_eq!(report["dataset"], "osd");
    assert_eq!(report["num_images"], 2);
    assert_eq!(report["per_image"].as_array().map(Vec::len), Some(2));
    assert!(report["model"]["weights"].as_str().is_some_and(|w| w.ends_with("model_final.pth")));
    assert!(report["visible"].is_object() && report["amodal"].is_object());

    // The saved predictions: one valid 480×640 record per image, with detections.
    let mut total = 0;
    for e in std::fs::read_dir(root.join("image_color")).unwrap() {
        let stem = e.unwrap().path().file_stem().unwrap().to_str().unwrap().to_string();
        let p = ImagePredictions::read(&preds.join(format!("{stem}.json"))).unwrap();
        assert_eq!((p.height, p.width), (480, 640));
        assert!(p.foreground.is_none());
        uoais::output::to_instances(&p).unwrap();
        total += p.instances.len();
    }
    assert!(total > 0, "score threshold 0 keeps the tiny model's detections");
    assert_eq!(schema_common::assert_valid_predictions_below(&preds), 2, "the saved predictions follow the JSON Schema");

    // Scoring the saved predictions gives the same report.
    let again = tmp.path().join("again.json");
    ok(&uoais(&["eval", "--dataset", "osd", "--root", s(&root), "--predictions", s(&preds), "--score-thresh", "0", "--no-progress", "--out", s(&again)]));
    assert_eq!(without(read_report(&again), &["model"]), without(report, &["model"]));
}

#[test]
fn eval_with_cgnet_saves_the_foreground_and_bad_weights_fail() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("osd");
    synth_osd(&root);
    let cgnet: PathBuf = test_fixture_dir("preprocess").join("cgnet_random.pth");
    let (report, preds) = (tmp.path().join("report.json"), tmp.path().join("preds"));
    ok(&eval_model(&root, &report, &["--cgnet", s(&cgnet), "--save-predictions", s(&preds)]));
    let r = read_report(&report);
    assert!(r["model"]["cgnet"].as_str().is_some_and(|p| p.ends_with("cgnet_random.pth")));
    let first = std::fs::read_dir(&preds).unwrap().next().unwrap().unwrap().path();
    let p = ImagePredictions::read(&first).unwrap();
    assert_eq!(p.foreground.as_ref().map(|f| f.size), Some([480, 640]));
    assert_eq!(schema_common::assert_valid_predictions_below(&preds), 2, "with the foreground, too");

    // The same with saved predictions (which carry the foreground).
    let again = tmp.path().join("again.json");
    ok(&uoais(&["eval", "--dataset", "osd", "--root", s(&root), "--predictions", s(&preds), "--score-thresh", "0", "--no-progress", "--out", s(&again)]));
    assert_eq!(without(read_report(&again), &["model"]), without(r, &["model"]));

    // --cgnet without the model has nothing to run CG-Net with.
    let out = uoais(&["eval", "--dataset", "osd", "--root", s(&root), "--predictions", s(&preds), "--cgnet", s(&cgnet), "--out", s(&again)]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("need the model (--weights)"));

    // A foreign checkpoint as weights fails before any image is processed.
    let out = uoais(&["eval", "--dataset", "osd", "--root", s(&root), "--weights", s(&cgnet), "--config", "tiny_rgbd", "--no-progress", "--out", s(&tmp.path().join("x.json"))]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && !err.contains("panicked") && err.contains(s(&cgnet)), "{err}");
}
