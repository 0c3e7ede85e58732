//! The model shipped in the library (`models/depth-small`, `uoais::DEFAULT_MODEL`): what it is,
//! and that every command that needs a model runs it when neither `--weights` nor `--config`
//! is given, saying so in one line.

mod common;
use common::cli::{s, uoais};
use common::schema::assert_valid_predictions;

use std::path::{Path, PathBuf};
use uoais::config::BackboneKind;
use uoais::DEFAULT_MODEL;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn sample_pair() -> (PathBuf, PathBuf) {
    let osd = root().join("assets/osd_sample");
    (osd.join("image_color/test42.png"), osd.join("disparity/test42.png"))
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn the_shipped_model_is_the_documented_depth_only_network() {
    let cfg = DEFAULT_MODEL.config().expect("the shipped config parses");
    assert_eq!(cfg.backbone.kind, BackboneKind::Depth, "the shipped model is depth-only");
    assert_eq!(cfg.input.img_size, (320, 240));
    // The compiled-in files are the repository's files.
    let on_disk = std::fs::read(root().join("models/depth-small/model.safetensors")).unwrap();
    assert_eq!(on_disk, DEFAULT_MODEL.weights(), "models/depth-small/model.safetensors and the compiled-in weights differ: rebuild");
    assert!(DEFAULT_MODEL.weights().len() <= 30 << 20, "the shipped weights exceed 30 MB");
    let iters = DEFAULT_MODEL.iterations().expect("the shipped weights record their training iteration");
    assert!(iters > 0);
    // Strict loading: every tensor of the architecture present with its shape, nothing more.
    DEFAULT_MODEL.predictor(&cfg, &candle_core::Device::Cpu).expect("the shipped weights load strictly");
    // The state dict holds no NaN/inf (Predictor refuses them, but say which file).
    uoais::check_finite(&DEFAULT_MODEL.state_dict().unwrap(), "shipped").unwrap();
}

#[test]
fn infer_without_weights_runs_the_shipped_model_and_says_so() {
    let (rgb, depth) = sample_pair();
    let out = tempfile::tempdir().unwrap();
    let o = uoais(&["infer", "--threads", "2", "--rgb", s(&rgb), "--depth", s(&depth), "--out", s(out.path())]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    let said: Vec<&str> = err.lines().filter(|l| l.contains("shipped model")).collect();
    assert_eq!(said.len(), 1, "exactly one line names the shipped model: {err}");
    assert!(said[0].contains(DEFAULT_MODEL.name) && said[0].contains("docs/models/README.md"), "{err}");
    let json = out.path().join("test42.json");
    assert_valid_predictions(&json);
    assert!(out.path().join("test42.png").is_file());
    // The depth-only model needs no colour image.
    let out2 = tempfile::tempdir().unwrap();
    let o = uoais(&["infer", "--threads", "2", "--depth", s(&depth), "--out", s(out2.path()), "--no-vis"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Same instances with or without the colour image: the model does not look at it.
    let a: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let b: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out2.path().join("test42.json")).unwrap()).unwrap();
    assert_eq!(a["instances"], b["instances"]);
}

#[test]
fn a_config_without_weights_is_refused_with_what_to_do() {
    let (rgb, depth) = sample_pair();
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().join("o");
    for cmd in [
        vec!["infer", "--config", "depth", "--rgb", s(&rgb), "--depth", s(&depth), "--out", s(&dir)],
        vec!["serve", "--config", "rgbd", "--addr", "127.0.0.1:0"],
    ] {
        let o = uoais(&cmd);
        assert!(!o.status.success());
        let err = stderr(&o);
        assert!(err.contains("needs --weights") && err.contains("shipped model"), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    assert!(!dir.exists(), "a refused run leaves no output folder");
}

#[test]
fn eval_without_weights_or_predictions_scores_the_shipped_model() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("osd");
    let o = uoais(&["synth", "--out", s(&data), "--layout", "osd", "--num", "2", "--seed", "5", "--objects", "3..5", "--width", "320", "--height", "240", "--threads", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report = tmp.path().join("report.json");
    let o = uoais(&["eval", "--dataset", "osd", "--root", s(&data), "--threads", "2", "--out", s(&report), "--no-progress"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("shipped model"), "{}", stderr(&o));
    common::schema::assert_valid_report(&report);
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(v["model"]["config"], DEFAULT_MODEL.label());
    assert!(v["model"]["weights"].as_str().unwrap().contains("shipped"), "{v}");
}

#[test]
fn plan_on_a_frame_segments_it_first_like_infer_then_plan() {
    let (rgb, depth) = sample_pair();
    let tmp = tempfile::tempdir().unwrap();
    let o = uoais(&["infer", "--threads", "2", "--rgb", s(&rgb), "--depth", s(&depth), "--out", s(tmp.path()), "--no-vis"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json = tmp.path().join("test42.json");
    let n = serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&json).unwrap()).unwrap()["instances"].as_array().unwrap().len();
    assert!(n > 0, "the shipped model finds something on the sample frame");
    let read = |p: &Path| serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(p).unwrap()).unwrap();
    for target in 0..n.min(3) {
        let t = target.to_string();
        let (via_file, direct) = (tmp.path().join(format!("a{t}.json")), tmp.path().join(format!("b{t}.json")));
        let o = uoais(&["plan", "--predictions", s(&json), "--target", &t, "--out", s(&via_file)]);
        assert!(o.status.success(), "{}", stderr(&o));
        let o = uoais(&["plan", "--threads", "2", "--depth", s(&depth), "--rgb", s(&rgb), "--target", &t, "--out", s(&direct)]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stderr(&o).contains("shipped model"));
        common::schema::assert_follows(&via_file, "plan");
        common::schema::assert_follows(&direct, "plan");
        let (a, b) = (read(&via_file), read(&direct));
        for key in ["target", "target_occluded", "required", "steps"] {
            assert_eq!(a[key], b[key], "target {t}: {key} differs between infer+plan and plan --depth");
        }
        assert!(tmp.path().join(format!("b{t}.png")).is_file());
    }
    // With the camera known, "nearest" is in metres — when every instance has depth in its
    // visible mask (else pixels: a mix of units cannot be ordered).
    let metric = tmp.path().join("metric.json");
    let o = uoais(&["plan", "--threads", "2", "--depth", s(&depth), "--intrinsics", "615,615,320,240", "--target", "0", "--out", s(&metric)]);
    assert!(o.status.success(), "{}", stderr(&o));
    common::schema::assert_follows(&metric, "plan");
    let m = read(&metric);
    let geo_dir = tmp.path().join("geo");
    let o = uoais(&["infer", "--threads", "2", "--depth", s(&depth), "--intrinsics", "615,615,320,240", "--out", s(&geo_dir), "--no-vis"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let geo = read(&geo_dir.join("test42.json"));
    let all_3d = geo["geometry"]["instances"].as_array().unwrap().iter().all(|g| g["centroid_m"].is_array());
    assert_eq!(m["nearest"].as_str().unwrap().contains("metres"), all_3d, "{m}");
    assert!(m["steps"].as_array().unwrap().iter().all(|st| st["distance_m"].is_number() == all_3d), "{m}");
    // Neither predictions nor a frame: clap refuses before anything runs.
    let o = uoais(&["plan", "--target", "0", "--out", s(&tmp.path().join("x.json"))]);
    assert!(!o.status.success() && stderr(&o).contains("--predictions"), "{}", stderr(&o));
}
