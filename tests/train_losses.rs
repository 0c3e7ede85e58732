//! The seven loss terms from the official step's stored head outputs plus our targets, against
//! losses.json (1e-4 relative), and the losses' gradients against closed forms.
//!
//! `cargo test --release --test train_losses -- --nocapture`

mod common;

use anyhow::{ensure, Result};
use candle_core::{DType, Device, Tensor, Var};
use common::train::{rel, step_targets, train_rgbd_config, LEVELS};
use uoais::modeling::box_regression::Box2BoxTransform;
use uoais::train::losses::{
    bce_with_logits, fast_rcnn_losses, mask_loss, occlusion_loss, rpn_losses, LossDict, LOSS_ORDER,
};

const LOSS_REL_TOL: f64 = 1e-4;

#[test]
fn losses_from_reference_head_outputs_match_losses_json() -> Result<()> {
    let fx = common::train::open_step_fixture()?;
    let t = step_targets(&fx)?;
    let cfg = train_rgbd_config();
    let mut logits = Vec::new();
    let mut deltas = Vec::new();
    for l in LEVELS {
        logits.push(fx.tensor(&format!("rpn.objectness_logits.{l}"))?);
        deltas.push(fx.tensor(&format!("rpn.anchor_deltas.{l}"))?);
    }
    let (rpn_cls, rpn_loc) = rpn_losses(
        &logits,
        &deltas,
        &t.anchors,
        &[t.anchor_targets.clone()],
        &[t.gt.boxes.clone()],
        &Box2BoxTransform::new(cfg.rpn.bbox_reg_weights),
        cfg.rpn.batch_size_per_image,
    )?;
    let (cls, box_reg) = fast_rcnn_losses(
        &fx.tensor("roi.box.class_logits")?,
        &fx.tensor("roi.box.deltas")?,
        &[t.rois.clone()],
        &Box2BoxTransform::new(cfg.box_head.bbox_reg_weights),
    )?;
    let vis = mask_loss(&fx.tensor("roi.visible.logits")?, &t.visible_targets)?;
    let amo = mask_loss(&fx.tensor("roi.amodal.logits")?, &t.amodal_targets)?;
    let occ = occlusion_loss(&fx.tensor("roi.occlusion.logits")?, &t.occluded)?;
    let mut d = LossDict::default();
    for (n, v) in [
        ("loss_cls", cls),
        ("loss_box_reg", box_reg),
        ("loss_visible_mask", vis),
        ("loss_amodal_mask", amo),
        ("loss_occ_cls", occ),
        ("loss_rpn_cls", rpn_cls),
        ("loss_rpn_loc", rpn_loc),
    ] {
        d.insert(n, v);
    }
    let (reference, ref_total) = fx.losses()?;
    let ours = d.values()?;
    ensure!(ours.iter().map(|(n, _)| n.as_str()).eq(LOSS_ORDER), "loss names / order differ");
    ensure!(reference.iter().map(|(n, _)| n.as_str()).eq(LOSS_ORDER), "losses.json order differs from LOSS_ORDER");
    let mut worst: f64 = 0.0;
    for ((n, v), (_, r)) in ours.iter().zip(&reference) {
        let e = rel(*v as f64, *r);
        println!("{n:<20} ours {v:<14.9e} ref {r:<14.9e} rel {e:.2e}");
        worst = worst.max(e);
    }
    let total = d.total()?.to_scalar::<f32>()? as f64;
    println!("{:<20} ours {total:<14.9e} ref {ref_total:<14.9e} rel {:.2e}", "total", rel(total, ref_total));
    ensure!(worst <= LOSS_REL_TOL && rel(total, ref_total) <= LOSS_REL_TOL, "worst relative loss error {worst:e}");
    Ok(())
}

#[test]
fn bce_is_stable_and_its_gradient_is_sigmoid_minus_target() -> Result<()> {
    let x = Var::from_vec(vec![-100f32, -2.0, 0.0, 3.0, 100.0], 5, &Device::Cpu)?;
    let y = Tensor::new(&[0f32, 1.0, 1.0, 0.0, 1.0], &Device::Cpu)?;
    let l = bce_with_logits(x.as_tensor(), &y)?;
    let v = l.to_vec1::<f32>()?;
    let expect = [0.0f32, 2.126928, std::f32::consts::LN_2, 3.048587, 0.0];
    for (a, b) in v.iter().zip(expect) {
        ensure!((a - b).abs() < 1e-5, "bce {v:?}");
    }
    let g = l.sum_all()?.backward()?;
    let g = g.get(&x).unwrap().to_vec1::<f32>()?;
    let xs = x.to_vec1::<f32>()?;
    let ys = y.to_vec1::<f32>()?;
    for i in 0..5 {
        let s = 1.0 / (1.0 + (-xs[i]).exp());
        ensure!((g[i] - (s - ys[i])).abs() < 1e-6, "grad {g:?}");
    }
    Ok(())
}

#[test]
fn weighted_occlusion_loss_and_edge_cases() -> Result<()> {
    let dev = Device::Cpu;
    let logits = Var::from_vec(vec![0.5f32, -0.5, 1.0, 2.0, -1.0, 0.0], (3, 2), &dev)?;
    // one occluded of three: w = [1, 2]
    let l = occlusion_loss(logits.as_tensor(), &[false, true, false])?;
    let lp = |a: f32, b: f32, k: usize| {
        let m = a.max(b);
        let lse = m + ((a - m).exp() + (b - m).exp()).ln();
        [a, b][k] - lse
    };
    let expect = -(lp(0.5, -0.5, 0) + 2.0 * lp(1.0, 2.0, 1) + lp(-1.0, 0.0, 0)) / 4.0;
    ensure!((l.to_scalar::<f32>()? - expect).abs() < 1e-6);
    // gradient exists and is finite
    let g = l.backward()?;
    ensure!(g.get(&logits).unwrap().abs()?.max_all()?.to_scalar::<f32>()?.is_finite());
    // nothing occluded: finite; everything occluded: NaN (as the reference)
    ensure!(occlusion_loss(logits.as_tensor(), &[false, false, false])?.to_scalar::<f32>()?.is_finite());
    ensure!(occlusion_loss(logits.as_tensor(), &[true, true, true])?.to_scalar::<f32>()?.is_nan());
    // no foreground: mask loss is zero with a graph
    let empty = Var::zeros((0, 1, 28, 28), DType::F32, &dev)?;
    ensure!(mask_loss(empty.as_tensor(), &[])?.to_scalar::<f32>()? == 0.0);
    Ok(())
}
