//! The solver against the official first step (tests/fixtures/train_rgbd): clip by value,
//! weight decay after clipping, momentum buffer, update with the warm-up LR; frozen and
//! gradient-less parameters; the LR schedule of the fixture's run.
//!
//! `cargo test --release --test train_solver -- --nocapture`

mod common;

use anyhow::{ensure, Result};
use candle_core::{DType, Device, Tensor, Var};
use common::train::train_rgbd_config;
use uoais::train::lr_schedule::WarmupMultiStepLr;
use uoais::train::params::is_trainable;
use uoais::train::solver::{Param, Sgd};
use uoais_dev::fixture::compare;

#[test]
fn first_sgd_step_matches_momentum_and_params_after() -> Result<()> {
    let fx = common::train::open_step_fixture()?;
    let cfg = train_rgbd_config();
    let lr = WarmupMultiStepLr::new(&cfg.solver)?.lr(0);
    ensure!((lr - 1.25e-6).abs() < 1e-18, "lr(0) = {lr}");
    let names = fx.grad_names();
    let mut params = Vec::new();
    for n in &names {
        ensure!(is_trainable(n, &cfg), "{n} should be trainable");
        params.push(Param { name: n.clone(), var: Var::from_tensor(&fx.tensor(&format!("param_before.{n}"))?)? });
    }
    // one extra trainable parameter that gets no gradient: must stay untouched (no decay either)
    let unused = Var::from_tensor(&Tensor::ones((3, 3), DType::F32, &Device::Cpu)?)?;
    params.push(Param { name: "roi_heads.occ_cls_mask_head.deconv.weight".into(), var: unused.clone() });
    let mut sgd = Sgd::new(params, &cfg.solver)?;
    let grads: Vec<(String, Tensor)> = names.iter().map(|n| Ok((n.clone(), fx.grad(n)?))).collect::<Result<_>>()?;
    let report = sgd.step_with(|p| grads.iter().find(|(n, _)| *n == p.name).map(|(_, g)| g.clone()), lr)?;
    ensure!(report.updated == names.len() && report.skipped == 1, "{report:?}");
    ensure!(sgd.momentum_of("roi_heads.occ_cls_mask_head.deconv.weight").is_none());
    ensure!(unused.as_tensor().sum_all()?.to_scalar::<f32>()? == 9.0);
    let mut ok = true;
    for n in &names {
        let m = compare(&format!("momentum_after.{n}"), sgd.momentum_of(n).unwrap(), &fx.tensor(&format!("momentum_after.{n}"))?, 1e-6)?;
        let p = sgd.params().iter().find(|p| p.name == *n).unwrap();
        let after = fx.tensor(&format!("param_after.{n}"))?;
        let rel = compare(&format!("param_after.{n}"), p.var.as_tensor(), &after, 0.0)?;
        let rel_err = rel.max_abs_diff / rel.max_abs_ref.max(1e-30);
        println!("{m}\n  param_after.{n}: max|Δ| {:.3e}  relative {:.2e}", rel.max_abs_diff, rel_err);
        ok &= m.ok() && rel_err <= 1e-5;
    }
    ensure!(ok, "a momentum buffer or updated parameter is off");
    Ok(())
}

#[test]
fn frozen_parameters_are_the_reference_ones() -> Result<()> {
    let fx = common::train::open_step_fixture()?;
    let cfg = train_rgbd_config();
    // grad_norms.json: null = frozen (11) or trainable-but-unused (the occlusion head's deconv).
    let norms = fx.grad_norms()?;
    let mut frozen = 0;
    for (n, v) in &norms {
        let unused = n.starts_with("roi_heads.occ_cls_mask_head.deconv.");
        ensure!(is_trainable(n, &cfg) == (v.is_some() || unused), "{n}: trainable {} but grad {:?}", is_trainable(n, &cfg), v);
        frozen += (!is_trainable(n, &cfg)) as usize;
    }
    println!("{} parameters in grad_norms.json, {frozen} frozen", norms.len());
    ensure!(frozen == 11 && norms.len() == 226);
    let n = "backbone.bottom_up_rgb.stem.conv1.weight";
    ensure!(!is_trainable(n, &cfg));
    let before = fx.f32(&format!("param_before.{n}"))?;
    ensure!(before == fx.f32(&format!("param_after.{n}"))?, "the reference's frozen stem changed");
    Ok(())
}

#[test]
fn momentum_accumulates_and_norm_clipping_rescales() -> Result<()> {
    let dev = Device::Cpu;
    let mut cfg = train_rgbd_config().solver;
    cfg.clip_type = "norm".into();
    cfg.clip_value = 1.0;
    cfg.weight_decay = 0.0;
    let v = Var::from_vec(vec![0f32, 0.0], 2, &dev)?;
    let mut sgd = Sgd::new(vec![Param { name: "w".into(), var: v.clone() }], &cfg)?;
    let g = Tensor::new(&[3f32, 4.0], &dev)?; // norm 5 → scaled to norm 1
    sgd.step_with(|_| Some(g.clone()), 1.0)?;
    let b1 = sgd.momentum_of("w").unwrap().to_vec1::<f32>()?;
    ensure!((b1[0] - 0.6).abs() < 1e-6 && (b1[1] - 0.8).abs() < 1e-6, "{b1:?}");
    sgd.step_with(|_| Some(g.clone()), 1.0)?;
    let b2 = sgd.momentum_of("w").unwrap().to_vec1::<f32>()?;
    ensure!((b2[0] - (0.9 * 0.6 + 0.6)).abs() < 1e-6, "{b2:?}");
    let w = v.to_vec1::<f32>()?;
    ensure!((w[0] + 0.6 + 1.14).abs() < 1e-6, "{w:?}");
    Ok(())
}
