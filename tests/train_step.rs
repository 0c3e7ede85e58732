//! One whole training step of the tiny RGB-D model against the official deterministic step
//! (tests/fixtures/train_rgbd): forward in training mode, every loss term, backward (gradient
//! norms of all 213 parameters with a gradient, full gradients of 18 tensors), one SGD step
//! (momentum buffers, parameters after).
//!
//! Two variants: our own RPN proposals, and the reference's proposals fed in (removes the
//! proposal-box jitter the fixture README describes).
//!
//! `cargo test --release --test train_step -- --nocapture`

mod common;

use anyhow::{ensure, Context, Result};
use candle_core::{DType, Device, Tensor};
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;
use common::train::{rel, train_rgbd_config, StepFixture};
use uoais::modeling::proposal_generator::Proposals;
use uoais::train::lr_schedule::WarmupMultiStepLr;
use uoais::train::mapper::TrainSample;
use uoais::train::model_train::{SamplingMode, StepOverrides, UoaisTrainModel};
use uoais::train::params::{var_builder, ParamStore};
use uoais::train::rng::seeded;
use uoais::train::solver::Sgd;
use uoais_dev::fixture::{compare, test_fixture_dir};
use uoais::util::trace::Trace;

struct Outcome {
    worst_loss: f64,
    worst_head_norm: f64,
    worst_backbone_norm: f64,
    worst_depth_norm: f64,
    worst_grad: f64,
    depth_stem_grad: f64,
    worst_param_after: f64,
}

fn step(fx: &StepFixture, feed_reference_proposals: bool) -> Result<Outcome> {
    let cfg = train_rgbd_config();
    let ckpt = test_fixture_dir("tiny_rgbd").join("model_final.pth");
    let weights: HashMap<String, Tensor> = uoais::checkpoint::load_state_dict(&ckpt)?.into_iter().collect();
    let store = Arc::new(ParamStore::new(weights, &cfg, None, &Device::Cpu));
    let mut model = UoaisTrainModel::load(&cfg, var_builder(store.clone()))?;
    model.sampling = SamplingMode::Identity;
    let image = fx.u8("input.image_chw_uint8")?;
    let shape = fx.shape("input.image_chw_uint8")?;
    let sample = TrainSample { image, channels: shape[0], height: shape[1], width: shape[2], gt: fx.gt()? };
    let overrides = StepOverrides {
        proposals: feed_reference_proposals.then(|| -> Result<Vec<Proposals>> {
            Ok(vec![Proposals {
                boxes: fx.boxes("rpn.proposals.boxes")?,
                objectness_logits: fx.f32("rpn.proposals.objectness_logits")?,
            }])
        }).transpose()?,
    };
    let label = if feed_reference_proposals { "reference proposals" } else { "own proposals" };
    let t0 = Instant::now();
    let mut trace = Trace::on();
    let losses = model.forward_train(&[sample], &mut seeded(0, 0), &overrides, &mut trace)?;
    let total = losses.total()?;
    let t_fwd = t0.elapsed().as_secs_f64();
    let grads = total.backward()?;
    println!("[{label}] forward {:.2} s, backward {:.2} s (1 image 640x480)", t_fwd, t0.elapsed().as_secs_f64() - t_fwd);

    // losses
    let (reference, ref_total) = fx.losses()?;
    let mut worst_loss: f64 = 0.0;
    for ((n, v), (rn, r)) in losses.values()?.iter().zip(&reference) {
        ensure!(n == rn, "loss order: {n} vs {rn}");
        let e = rel(*v as f64, *r);
        println!("  {n:<20} ours {v:<14.8e} ref {r:<14.8e} rel {e:.2e}");
        worst_loss = worst_loss.max(e);
    }
    let tv = total.to_scalar::<f32>()? as f64;
    println!("  {:<20} ours {tv:<14.8e} ref {ref_total:<14.8e} rel {:.2e}", "total", rel(tv, ref_total));
    for name in ["rpn.proposals.boxes", "roi.sampled.boxes", "roi.box.class_logits", "roi.visible.logits", "roi.occlusion.logits"] {
        let ours = trace.get(name).with_context(|| format!("trace has no {name}"))?;
        let c = compare(name, ours, &fx.tensor(name)?, 2e-4)?;
        println!("  {c}");
    }

    // gradient norms
    let params = store.trainable();
    let norms = fx.grad_norms()?;
    let (mut wh, mut wb, mut wd) = (0f64, 0f64, 0f64);
    let (mut wh_name, mut wb_name, mut wd_name) = (String::new(), String::new(), String::new());
    let mut with_grad = 0;
    for (n, reference) in &norms {
        let Some(p) = params.iter().find(|p| &p.name == n) else {
            ensure!(reference.is_none(), "{n}: the reference has a gradient but it is not trainable here");
            continue;
        };
        let g = grads.get(p.var.as_tensor());
        match (g, reference) {
            (None, None) => {}
            (Some(g), Some(r)) => {
                with_grad += 1;
                let ours = g.to_dtype(DType::F64)?.sqr()?.sum_all()?.to_scalar::<f64>()?.sqrt();
                let e = rel(ours, *r);
                if e > 1e-4 && !n.starts_with("backbone.") {
                    println!("  norm {n:<64} ours {ours:.6e} ref {r:.6e} rel {e:.2e}");
                }
                if n.starts_with("backbone.bottom_up_depth.") {
                    if e > wd {
                        (wd, wd_name) = (e, n.clone());
                    }
                } else if n.starts_with("backbone.") {
                    if e > wb {
                        (wb, wb_name) = (e, n.clone());
                    }
                } else if e > wh {
                    (wh, wh_name) = (e, n.clone());
                }
            }
            (g, r) => anyhow::bail!("{n}: gradient present here {} vs reference {}", g.is_some(), r.is_some()),
        }
    }
    println!("  grad norms: {with_grad} tensors; worst head {wh:.2e} ({wh_name}); worst RGB/fusion/FPN {wb:.2e} ({wb_name}); worst depth branch {wd:.2e} ({wd_name})");
    ensure!(with_grad == 213, "{with_grad} parameters with a gradient, reference 213");

    // full gradients
    let mut worst_grad: f64 = 0.0;
    let mut depth_stem_grad = f64::NAN;
    for n in fx.grad_names() {
        let p = params.iter().find(|p| p.name == n).with_context(|| format!("{n} not trainable"))?;
        let g = grads.get(p.var.as_tensor()).with_context(|| format!("{n}: no gradient"))?;
        let c = compare(&format!("grad.{n}"), g, &fx.grad(&n)?, 0.0)?;
        let e = c.max_abs_diff / c.max_abs_ref.max(1e-30);
        println!("  grad {n:<62} max|Δ|/max|ref| {e:.2e}");
        worst_grad = worst_grad.max(e);
        if n == DEPTH_STEM {
            depth_stem_grad = e;
        }
    }

    // one SGD step
    let lr = WarmupMultiStepLr::new(&cfg.solver)?.lr(0);
    let mut sgd = Sgd::new(params.clone(), &cfg.solver)?;
    let report = sgd.step(&grads, lr)?;
    println!("  SGD step: {} updated, {} without gradient skipped", report.updated, report.skipped);
    let mut worst_param_after: f64 = 0.0;
    for n in fx.grad_names() {
        let p = params.iter().find(|p| p.name == n).unwrap();
        let c = compare(&n, p.var.as_tensor(), &fx.tensor(&format!("param_after.{n}"))?, 0.0)?;
        // Relative to the tensor's magnitude, floored at 1e-3: a bias of magnitude 3e-5 moves
        // by lr·momentum ≈ 1e-7, so a plain relative measure would grade gradient noise, not
        // the update.
        let e = c.max_abs_diff / c.max_abs_ref.max(PARAM_SCALE_FLOOR);
        let m = compare(&n, sgd.momentum_of(&n).unwrap(), &fx.tensor(&format!("momentum_after.{n}"))?, 0.0)?;
        println!("  after {n:<62} param rel {e:.2e}  momentum max|Δ| {:.2e} (max {:.2})", m.max_abs_diff, m.max_abs_ref);
        worst_param_after = worst_param_after.max(e);
    }
    let frozen = "backbone.bottom_up_rgb.stem.conv1.weight";
    let w = store.state_dict().remove(frozen).context("frozen stem not loaded")?;
    let c = compare(frozen, &w, &fx.tensor(&format!("param_after.{frozen}"))?, 0.0)?;
    ensure!(c.max_abs_diff == 0.0, "frozen stem changed");
    Ok(Outcome {
        worst_loss,
        worst_head_norm: wh,
        worst_backbone_norm: wb,
        worst_depth_norm: wd,
        worst_grad,
        depth_stem_grad,
        worst_param_after,
    })
}

/// Magnitude floor of the param_after comparison.
const PARAM_SCALE_FLOOR: f64 = 1e-3;

/// Worst relative grad-norm error of the depth ResNet branch (measured 5.9e-4 at the stem,
/// ≤ 3.1e-4 elsewhere; the reference's own 1- vs 2-thread spread is 1.8e-3 there). It was 3.3e-2
/// (stem) / 9e-3 (res_2..res_4) while the backbone convs summed in f32: a few ReLU inputs of
/// res_4 / res_5 within f32 rounding of zero carry large gradients, and the depth branch's
/// gradients (sums with ~100× cancellation) follow whichever side of zero they land on; the
/// official step lands them where exact arithmetic does (see src/ops/conv/accurate.rs).
const DEPTH_BRANCH_NORM_TOL: f64 = 1e-3;

/// The first depth conv's full gradient, max|Δ| / max|ref| (measured 1.3e-3; the reference's
/// 1- vs 2-thread spread is 0.20 / 69 = 2.9e-3; 3.6e-2 with f32 backbone sums).
const DEPTH_STEM_GRAD_TOL: f64 = 3e-3;

const DEPTH_STEM: &str = "backbone.bottom_up_depth.stem.conv_1.weight";

#[test]
fn training_step_matches_the_official_step() -> Result<()> {
    let fx = StepFixture::open()?;
    let own = step(&fx, false)?;
    println!(
        "own proposals: losses {:.2e}, head norms {:.2e}, RGB/fusion/FPN norms {:.2e}, depth-branch norms {:.2e}, grads {:.2e}, params {:.2e}",
        own.worst_loss, own.worst_head_norm, own.worst_backbone_norm, own.worst_depth_norm, own.worst_grad, own.worst_param_after
    );
    ensure!(own.worst_loss <= 1e-4, "a loss term is off by {:.2e} relative", own.worst_loss);
    ensure!(own.worst_head_norm <= 1e-3, "a head gradient norm is off by {:.2e}", own.worst_head_norm);
    ensure!(own.worst_backbone_norm <= 1e-3, "an RGB/fusion/FPN gradient norm is off by {:.2e}", own.worst_backbone_norm);
    ensure!(own.worst_depth_norm <= DEPTH_BRANCH_NORM_TOL, "a depth-branch gradient norm is off by {:.2e}", own.worst_depth_norm);
    ensure!(own.depth_stem_grad <= DEPTH_STEM_GRAD_TOL, "the depth stem gradient is off by {:.2e}", own.depth_stem_grad);
    ensure!(own.worst_param_after <= 1e-5, "a parameter after the step is off by {:.2e}", own.worst_param_after);
    Ok(())
}

/// The README suggests feeding the reference proposals to remove box jitter; measured, the
/// gradients hardly move (head norms 3.5e-4, RGB/fusion/FPN 6.9e-4, depth branch 5.9e-4 either
/// way; loss_box_reg 2e-6 instead of 1.3e-5), so the remaining differences are not proposal
/// jitter and this variant only reports. `cargo test --release --test train_step -- --ignored --nocapture`
#[test]
#[ignore]
fn training_step_with_reference_proposals() -> Result<()> {
    let fx = StepFixture::open()?;
    let fed = step(&fx, true)?;
    println!(
        "reference proposals: losses {:.2e}, head norms {:.2e}, RGB/fusion/FPN norms {:.2e}, depth-branch norms {:.2e}, grads {:.2e}, params {:.2e}",
        fed.worst_loss, fed.worst_head_norm, fed.worst_backbone_norm, fed.worst_depth_norm, fed.worst_grad, fed.worst_param_after
    );
    ensure!(fed.worst_loss <= 1e-4 && fed.worst_param_after <= 1e-5);
    Ok(())
}
