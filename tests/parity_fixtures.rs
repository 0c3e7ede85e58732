//! The parity harness on fixtures other than the complete tiny ones: the full-width official
//! models (weights rebuilt from their recipe, only a subset of stage tensors stored), a trimmed
//! copy of the tiny RGB-D fixture, and a fixture with nothing to compare.

use std::collections::HashMap;
use std::path::Path;
use uoais_dev::fixture::test_fixture_dir;
use uoais_dev::parity::{Check, ParityRun};

fn run(dir: &Path) -> ParityRun {
    uoais_dev::parity::run(dir, None).unwrap_or_else(|e| panic!("parity run on {}: {e:#}", dir.display()))
}

fn end_to_end(run: &ParityRun) -> (usize, usize, usize) {
    run.report
        .checks
        .iter()
        .find_map(|c| match c {
            Check::Matched { name, matched, expected, ours, .. } if name.starts_with("end-to-end") => Some((*matched, *expected, *ours)),
            _ => None,
        })
        .expect("an end-to-end check")
}

/// Full width, chained from the input: FPN, RPN head, proposals, detections and the final
/// instances of the official model on a real OSD frame.
fn full(name: &str) {
    let dir = test_fixture_dir(name);
    let run = run(&dir);
    println!("{}:\n{}", dir.display(), run.report.table());
    let problems = run.report.problems();
    assert!(problems.is_empty(), "{name}:\n{}", problems.join("\n"));
    for needed in ["fpn.p2", "fpn.p6", "rpn.objectness_logits.p2", "det.scores", "end-to-end matched scores"] {
        assert!(run.report.checks.iter().any(|c| !c.skipped() && c.name() == needed), "{name}: {needed} was not compared");
    }
    let (matched, expected, ours) = end_to_end(&run);
    assert_eq!((matched, ours), (expected, expected), "{name}: end-to-end instances");
    assert_eq!(expected, 20, "{name}: the fixture's DETECTIONS_PER_IMAGE");
}

#[test]
fn full_width_rgbd_official_model() {
    full("full_rgbd");
}

#[test]
fn full_width_depth_official_model() {
    full("full_depth");
}

/// Copies `tiny_rgbd` without the tensors `drop` selects.
fn trimmed_copy(dst: &Path, drop: impl Fn(&str) -> bool) {
    let src = test_fixture_dir("tiny_rgbd");
    for f in ["config.yaml", "model_final.pth", "rgb.png", "depth.png"] {
        std::fs::copy(src.join(f), dst.join(f)).unwrap();
    }
    let tensors = candle_core::safetensors::load(src.join("activations.safetensors"), &candle_core::Device::Cpu).unwrap();
    let kept: HashMap<String, candle_core::Tensor> = tensors.into_iter().filter(|(k, _)| !drop(k)).collect();
    candle_core::safetensors::save(&kept, dst.join("activations.safetensors")).unwrap();
}

#[test]
fn trimmed_fixture_runs_what_it_can_and_lists_the_rest() {
    let tmp = tempfile::tempdir().unwrap();
    trimmed_copy(tmp.path(), |k| k.starts_with("backbone.") || k.starts_with("rpn.anchor_deltas."));
    let run = run(tmp.path());
    println!("{}", run.report.table());
    let problems = run.report.problems();
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    let skipped: Vec<&str> = run.report.skipped().iter().map(|c| c.name()).collect();
    assert!(skipped.iter().any(|s| s.starts_with("fpn (fed")), "the FPN is chained when backbone.* is missing: {skipped:?}");
    assert!(skipped.iter().any(|s| s.starts_with("rpn decoding")), "decoding needs rpn.anchor_deltas.*: {skipped:?}");
    assert!(skipped.contains(&"rpn.anchor_deltas.p2"), "{skipped:?}");
    // What the trimmed fixture still has is compared: the FPN chained, every head and the end.
    for compared in ["fpn.p2", "rpn.objectness_logits.p2", "box.class_logits", "mask.visible.logits", "final.boxes"] {
        assert!(run.report.checks.iter().any(|c| !c.skipped() && c.name() == compared), "{compared} was not compared");
    }
    let (matched, expected, ours) = end_to_end(&run);
    assert_eq!((matched, ours), (expected, expected));
}

#[test]
fn a_fixture_with_nothing_to_compare_fails() {
    let tmp = tempfile::tempdir().unwrap();
    trimmed_copy(tmp.path(), |_| true);
    std::fs::remove_file(tmp.path().join("rgb.png")).unwrap();
    let run = run(tmp.path());
    assert_eq!(run.report.compared(), 0, "{}", run.report.table());
    assert!(!run.report.all_ok());
    assert!(run.report.problems().iter().any(|p| p.contains("nothing could be compared")));
}

#[test]
fn a_real_difference_still_fails_a_trimmed_fixture() {
    let tmp = tempfile::tempdir().unwrap();
    trimmed_copy(tmp.path(), |k| k.starts_with("backbone."));
    // Corrupt one reference tensor the trimmed fixture keeps.
    let path = tmp.path().join("activations.safetensors");
    let mut tensors = candle_core::safetensors::load(&path, &candle_core::Device::Cpu).unwrap();
    let t = tensors.get("rpn.objectness_logits.p3").unwrap();
    let bumped = (t + 1.0).unwrap();
    tensors.insert("rpn.objectness_logits.p3".into(), bumped);
    candle_core::safetensors::save(&tensors, &path).unwrap();
    let run = run(tmp.path());
    let problems = run.report.problems();
    assert!(problems.iter().any(|p| p.starts_with("rpn.objectness_logits.p3")), "{problems:?}");
}

/// The command line: a trimmed fixture passes and lists its skips; an empty one fails; the
/// training step runs as `parity MODEL --train STEP`.
#[test]
fn parity_command_on_trimmed_empty_and_training_fixtures() {
    let uoais = env!("CARGO_BIN_EXE_uoais");
    let tmp = tempfile::tempdir().unwrap();
    let (trimmed, empty) = (tmp.path().join("trimmed"), tmp.path().join("empty"));
    std::fs::create_dir_all(&trimmed).unwrap();
    std::fs::create_dir_all(&empty).unwrap();
    trimmed_copy(&trimmed, |k| k.starts_with("backbone."));
    trimmed_copy(&empty, |_| true);
    std::fs::remove_file(empty.join("depth.png")).unwrap();
    let out = std::process::Command::new(uoais).arg("parity").arg(&trimmed).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("skipped: not in fixture"), "{text}");
    let out = std::process::Command::new(uoais).arg("parity").arg(&empty).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nothing could be compared"));
    let out = std::process::Command::new(uoais)
        .args(["parity", &test_fixture_dir("tiny_rgbd").display().to_string(), "--train", &test_fixture_dir("train_rgbd").display().to_string()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("gradient norms: 213 tensors") && text.contains("step matches"), "{text}");
}
