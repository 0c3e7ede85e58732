//! `uoais train --eval` end to end through the binary, on the tiny UOAIS-Net (tests/fixtures/
//! tiny_rgbd weights and 3-image UOAIS-Sim set, 320×240) with a 3-image OSD-layout folder made
//! by `uoais synth --layout osd`:
//!
//! * eval.jsonl holds one row per evaluation (every 2 iterations and the last), and each row's
//!   metrics equal what `uoais eval --weights` reports for the checkpoint of that iteration;
//! * evaluating does not change training: the final weights equal, bit for bit, those of the
//!   same run without --eval, and a kill-and-resume with --eval rewrites the rows after the
//!   checkpoint and ends with the same weights and rows;
//! * weights holding NaN (--weights, or a checkpoint --resume picks up) are refused with the
//!   tensor's name.
//!
//! `cargo test --release --test train_eval_hook -- --nocapture`

mod common;
use common::cli::s;
use anyhow::{ensure, Context, Result};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use uoais_dev::fixture::test_fixture_dir;

fn uoais(args: &[&str]) -> Result<Output> {
    let out = Command::new(env!("CARGO_BIN_EXE_uoais")).args(args).output().context("cannot run the uoais binary")?;
    println!("$ uoais {}\n{}{}", args.join(" "), String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    Ok(out)
}

fn ok(args: &[&str]) -> Result<Output> {
    let out = uoais(args)?;
    ensure!(out.status.success(), "uoais {} failed: {}", args.join(" "), String::from_utf8_lossy(&out.stderr));
    Ok(out)
}

struct Setup {
    _tmp: tempfile::TempDir,
    root: PathBuf,
    config: PathBuf,
    osd: PathBuf,
    data: PathBuf,
    weights: PathBuf,
}

/// The tiny model's config at 320×240 with the short-run settings of train_resume_tiny, and a
/// synthetic OSD folder at the same size.
fn setup() -> Result<Setup> {
    let fx = test_fixture_dir("tiny_rgbd");
    let tmp = tempfile::tempdir()?;
    let root = tmp.path().to_path_buf();
    let config = root.join("tiny320.yaml");
    let yaml = format!(
        "_BASE_: {}\nINPUT:\n  IMG_SIZE: [320, 240]\nMODEL:\n  RPN:\n    PRE_NMS_TOPK_TRAIN: 500\n    POST_NMS_TOPK_TRAIN: 200\n  ROI_HEADS:\n    BATCH_SIZE_PER_IMAGE: 64\nSOLVER:\n  IMS_PER_BATCH: 1\n  BASE_LR: 0.002\n",
        fx.join("config.yaml").display()
    );
    std::fs::write(&config, yaml)?;
    let osd = root.join("osd");
    ok(&["synth", "--out", s(&osd), "--layout", "osd", "--num", "3", "--width", "320", "--height", "240", "--objects", "3..6", "--seed", "5", "--quiet"])?;
    Ok(Setup { root, config, osd, data: fx.join("tiny_dataset"), weights: fx.join("model_final.pth"), _tmp: tmp })
}

fn train(st: &Setup, out: &Path, extra: &[&str]) -> Result<Output> {
    let mut args = vec![
        "train", "--config", s(&st.config), "--data", s(&st.data), "--out", s(out), "--iters", "4", "--checkpoint-period", "2",
        "--weights", s(&st.weights), "--threads", "1", "--quiet",
    ];
    args.extend_from_slice(extra);
    ok(&args)
}

fn rows(out: &Path) -> Result<Vec<Value>> {
    common::schema::assert_rows_follow(&out.join("eval.jsonl"), "eval_report");
    let text = std::fs::read_to_string(out.join("eval.jsonl"))?;
    text.lines().map(|l| serde_json::from_str(l).context("eval.jsonl row")).collect()
}

fn without_timing(mut v: Value) -> Value {
    if let Value::Object(m) = &mut v {
        m.remove("seconds");
    }
    v
}

const BLOCKS: [&str; 5] = ["num_images", "visible", "amodal", "occlusion", "occlusion_classification"];

#[test]
fn eval_rows_match_uoais_eval_and_leave_training_unchanged() -> Result<()> {
    let st = setup()?;
    let with_eval = st.root.join("with_eval");
    let eval_args = ["--eval", s(&st.osd), "--eval-period", "2"];
    let out = train(&st, &with_eval, &eval_args)?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    ensure!(stderr.contains("eval after 2/4 iterations") && stderr.contains("eval after 4/4 iterations"), "no evaluation summary on stderr");

    let r = rows(&with_eval)?;
    let iterations: Vec<u64> = r.iter().map(|v| v["iteration"].as_u64().unwrap_or(u64::MAX)).collect();
    assert_eq!(iterations, [1, 3], "one row after iteration 2 and one after the last");
    for row in &r {
        assert_eq!(row["dataset"], "osd");
        assert_eq!(row["num_images"], 3);
        assert_eq!(row["score_thresh"].as_f64(), Some(0.5));
        assert_eq!(row["nms_thresh"].as_f64(), Some(0.5));
        let it = row["iteration"].as_u64().unwrap_or_default();
        let weights = with_eval.join(format!("model_{it:07}.safetensors"));
        let report = st.root.join(format!("report_{it}.json"));
        ok(&["eval", "--dataset", "osd", "--root", s(&st.osd), "--weights", s(&weights), "--config", s(&st.config), "--out", s(&report), "--threads", "1", "--no-progress"])?;
        let expected: Value = serde_json::from_slice(&std::fs::read(&report)?)?;
        for b in BLOCKS {
            assert_eq!(row[b], expected[b], "iteration {it}: `{b}` differs from `uoais eval`");
        }
        println!("iteration {it}: eval.jsonl = uoais eval; visible {}", row["visible"]["result"]);
    }
    // The two evaluations see different weights.
    assert_ne!(r[0]["visible"], r[1]["visible"]);

    // Evaluating does not change training.
    let plain = st.root.join("plain");
    train(&st, &plain, &[])?;
    // Tensors, not file bytes: the safetensors header's metadata order varies between runs.
    let final_of = |d: &Path| -> Result<Vec<(String, Vec<u32>)>> {
        let sd = uoais::checkpoint::load_state_dict(&d.join("model_final.safetensors"))?;
        sd.iter().map(|(k, t)| Ok((k.clone(), t.flatten_all()?.to_vec1::<f32>()?.iter().map(|v| v.to_bits()).collect()))).collect()
    };
    ensure!(final_of(&plain)? == final_of(&with_eval)?, "final weights differ with --eval");
    ensure!(!plain.join("eval.jsonl").exists());

    // Killed after the first checkpoint, resumed with --eval: the row after it is logged again.
    let resumed = st.root.join("resumed");
    std::fs::create_dir(&resumed)?;
    for e in std::fs::read_dir(&with_eval)? {
        let p = e?.path();
        let name = p.file_name().context("file name")?.to_string_lossy().into_owned();
        if !name.starts_with("model_0000003") && !name.starts_with("model_final") {
            std::fs::copy(&p, resumed.join(&name))?;
        }
    }
    std::fs::write(resumed.join("last_checkpoint"), "model_0000001")?;
    train(&st, &resumed, &["--resume", "--eval", s(&st.osd), "--eval-period", "2"])?;
    let again = rows(&resumed)?;
    assert_eq!(again.len(), 2);
    assert_eq!(without_timing(again[0].clone()), without_timing(r[0].clone()), "the row before the checkpoint is kept");
    assert_eq!(without_timing(again[1].clone()), without_timing(r[1].clone()), "the row after it is recomputed identically");
    ensure!(final_of(&resumed)? == final_of(&with_eval)?, "resumed final weights differ");

    // A checkpoint holding NaN is refused on resume, naming the tensor.
    let bad_tensor = "roi_heads.box_predictor.cls_score.bias";
    let ckpt = resumed.join("model_0000003.safetensors");
    let mut sd = uoais::checkpoint::load_state_dict(&ckpt)?;
    let t = sd.get(bad_tensor).context("tensor")?;
    let nan = (t.ones_like()? * f64::NAN)?;
    sd.insert(bad_tensor.into(), nan);
    uoais::checkpoint::save_safetensors(&ckpt, &sd, Default::default())?;
    let out = uoais(&["train", "--config", s(&st.config), "--data", s(&st.data), "--out", s(&resumed), "--iters", "6", "--resume", "--quiet"])?;
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && !err.contains("panicked"));
    assert!(err.contains(bad_tensor) && err.contains("NaN") && err.contains("model_0000003"), "{err}");
    Ok(())
}

#[test]
fn nan_in_weights_is_refused_naming_the_tensor() -> Result<()> {
    let fx = test_fixture_dir("tiny_rgbd");
    let tmp = tempfile::tempdir()?;
    let mut sd = uoais::checkpoint::load_state_dict(&fx.join("model_final.pth"))?;
    let name = "backbone.fpn_lateral3.weight";
    let t = sd.get(name).context("tensor")?;
    let mut v = t.flatten_all()?.to_vec1::<f32>()?;
    v[5] = f32::NAN;
    v[9] = f32::INFINITY;
    sd.insert(name.into(), candle_core::Tensor::from_vec(v, t.dims(), &candle_core::Device::Cpu)?);
    let bad = tmp.path().join("bad.safetensors");
    uoais::checkpoint::save_safetensors(&bad, &sd, Default::default())?;
    let out = tmp.path().join("run");
    let r = uoais(&[
        "train", "--config", "tiny_rgbd", "--data", s(&fx.join("tiny_dataset")), "--out", s(&out), "--iters", "1", "--weights", s(&bad), "--quiet",
    ])?;
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && !err.contains("panicked"), "{err}");
    assert!(err.contains("--weights") && err.contains(name) && err.contains("2 of") && err.contains("bad.safetensors"), "{err}");
    assert!(!out.join("metrics.jsonl").exists(), "training started");
    Ok(())
}
