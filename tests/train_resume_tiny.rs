//! Kill-and-resume on the tiny UOAIS-Net (tests/fixtures/tiny_rgbd weights and its 3-image
//! UOAIS-Sim dataset, full augmentation): 4 iterations straight vs 2 + a lost third + resume →
//! bit-identical weights. Images are resized to 320×240 to keep the test short.
//!
//! `cargo test --release --test train_resume_tiny -- --nocapture`

use anyhow::{ensure, Result};
use candle_core::{Device, Tensor};
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;
use std::time::Instant;
use uoais::config::presets;
use uoais::train::dataset::UoaisSimSource;
use uoais::train::mapper::Mapper;
use uoais::train::model_train::RebuildingModel;
use uoais::train::params::var_builder;
use uoais::train::trainer::{open_store, train, TrainOptions};
use uoais_dev::fixture::test_fixture_dir;

fn run(dir: &std::path::Path, stop_before: Option<u64>, resume: bool) -> Result<BTreeMap<String, Vec<f32>>> {
    let fx = test_fixture_dir("tiny_rgbd");
    let mut cfg = presets::tiny_rgbd();
    cfg.input.img_size = (320, 240);
    cfg.solver.max_iter = 4;
    cfg.solver.ims_per_batch = 1;
    cfg.solver.base_lr = 0.002;
    cfg.rpn.pre_nms_topk_train = 500;
    cfg.rpn.post_nms_topk_train = 200;
    cfg.roi_heads.batch_size_per_image = 64;
    let mut opts = TrainOptions::from_config(&cfg, dir.to_path_buf());
    opts.checkpoint_period = 2;
    opts.log_period = 1;
    opts.progress = false;
    opts.stop_before = stop_before;
    let (store, resumed) = open_store(
        &opts,
        &cfg,
        resume,
        || -> Result<HashMap<String, Tensor>> {
            Ok(uoais::checkpoint::load_state_dict(&fx.join("model_final.pth"))?.into_iter().collect())
        },
        &Device::Cpu,
    )?;
    let model = RebuildingModel::new(&cfg, var_builder(store.clone()))?;
    let source = UoaisSimSource::open(&fx.join("tiny_dataset"), "train")?;
    let t = Instant::now();
    let s = train(&model, &store, resumed, Arc::new(source), Mapper::new(&cfg.input, true)?, &cfg, &opts)?;
    println!(
        "{}: iterations {}..{} in {:.1} s, last {:?}",
        dir.file_name().unwrap().to_string_lossy(),
        s.start_iteration,
        s.start_iteration + s.iterations_run,
        t.elapsed().as_secs_f64(),
        s.last_losses
    );
    for l in std::fs::read_to_string(dir.join("metrics.jsonl"))?.lines() {
        let v: serde_json::Value = serde_json::from_str(l)?;
        println!("  iter {} total {}", v["iteration"], v["total_loss"]);
    }
    Ok(store.state_dict().into_iter().map(|(k, v)| (k, v.flatten_all().unwrap().to_vec1::<f32>().unwrap())).collect())
}

#[test]
fn tiny_model_resumes_bit_identically() -> Result<()> {
    let tmp = tempfile::tempdir()?;
    let straight = run(&tmp.path().join("straight"), None, false)?;
    let dir = tmp.path().join("interrupted");
    let partial = run(&dir, Some(3), false)?;
    ensure!(partial != straight);
    let resumed = run(&dir, None, true)?;
    let differing: Vec<&String> = straight.keys().filter(|k| straight[*k] != resumed[*k]).collect();
    ensure!(differing.is_empty(), "{} tensors differ, e.g. {:?}", differing.len(), differing.first());
    // the weights load back as a checkpoint with the official names
    let final_sd = uoais::checkpoint::load_state_dict(&dir.join("model_final.safetensors"))?;
    ensure!(final_sd.contains_key("roi_heads.box_predictor.cls_score.weight") && final_sd.len() == straight.len());
    Ok(())
}
