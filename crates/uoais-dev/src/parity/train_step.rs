//! One whole training step against a golden step fixture (`uoais parity --train STEP --model
//! MODEL`): forward in training mode, every loss term, backward (the norm of every gradient,
//! full gradients of the tensors the fixture stores), one SGD step (parameters and momentum
//! after). The configuration comes from the step fixture, the weights from the model fixture.

use super::step_fixture::StepFixture;
use crate::fixture::compare;
use anyhow::{bail, ensure, Context, Result};
use candle_core::{DType, Device, Tensor};
use std::collections::HashMap;
use std::fmt::Write;
use std::path::Path;
use std::sync::Arc;
use uoais::train::lr_schedule::WarmupMultiStepLr;
use uoais::train::model_train::{SamplingMode, StepOverrides, UoaisTrainModel};
use uoais::train::params::{var_builder, ParamStore};
use uoais::train::rng::seeded;
use uoais::train::solver::Sgd;
use uoais::util::trace::Trace;

/// Loss terms, relative.
pub const LOSS_TOL: f64 = 1e-4;
/// Gradient norms of the heads and of the RGB / fusion / FPN part, relative.
pub const NORM_TOL: f64 = 1e-3;
/// Gradient norms of the depth ResNet branch (measured 5.9e-4 at the stem, ≤ 3.1e-4 elsewhere;
/// the reference's own 1- vs 2-thread spread is 1.8e-3 there). It was 3.3e-2 (stem) / 9e-3
/// (res_2..res_4) while the backbone convs summed in f32: a few ReLU inputs of res_4 / res_5
/// within f32 rounding of zero carry large gradients, and the depth branch's gradients (sums
/// with ~100× cancellation) follow whichever side of zero they land on; the official step lands
/// them where exact arithmetic does (see `ops/conv/tracked.rs`).
pub const DEPTH_BRANCH_NORM_TOL: f64 = 1e-3;
/// The first depth conv's full gradient, max|Δ| / max|ref| (measured 1.3e-3; the reference's
/// 1- vs 2-thread spread is 0.20 / 69 = 2.9e-3; 3.6e-2 with f32 backbone sums).
pub const DEPTH_STEM_GRAD_TOL: f64 = 3e-3;
/// Parameters after the step, relative to the tensor's magnitude floored at
/// [`PARAM_SCALE_FLOOR`]: a bias of magnitude 3e-5 moves by lr·momentum ≈ 1e-7, so a plain
/// relative measure would grade gradient noise, not the update.
pub const PARAM_TOL: f64 = 1e-5;
pub const PARAM_SCALE_FLOOR: f64 = 1e-3;

const DEPTH_STEM: &str = "backbone.bottom_up_depth.stem.conv_1.weight";

/// The worst relative error of one group and where it is.
#[derive(Debug, Clone, Default)]
pub struct Worst {
    pub value: f64,
    pub name: String,
}

impl Worst {
    fn add(&mut self, value: f64, name: &str) {
        if value > self.value || self.name.is_empty() {
            *self = Worst { value, name: name.to_string() };
        }
    }
}

/// What one step comparison measured.
#[derive(Debug, Default)]
pub struct StepReport {
    /// (name, ours, reference, relative error), in the official order.
    pub losses: Vec<(String, f64, f64, f64)>,
    pub total: (f64, f64),
    /// Intermediate tensors (proposals, sampled ROIs, head logits) under the 2e-4 rule, for
    /// information only: near-tied proposal logits may swap rows (the fixture README's proposal
    /// jitter), which moves every row-aligned comparison after it but not the losses.
    pub tensors: Vec<String>,
    pub with_gradient: usize,
    pub head_norm: Worst,
    pub backbone_norm: Worst,
    pub depth_norm: Worst,
    /// (name, max|Δ| / max|ref|) of every full gradient the fixture stores.
    pub grads: Vec<(String, f64)>,
    pub depth_stem_grad: Option<f64>,
    /// (name, parameter error, momentum max|Δ|) after the SGD step.
    pub after: Vec<(String, f64, f64)>,
    pub frozen_unchanged: usize,
}

impl StepReport {
    pub fn worst_loss(&self) -> f64 {
        self.losses.iter().map(|l| l.3).fold(0.0, f64::max)
    }

    pub fn worst_param_after(&self) -> f64 {
        self.after.iter().map(|a| a.1).fold(0.0, f64::max)
    }

    /// What is out of tolerance (empty when the step matches).
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        let mut check = |ok: bool, what: String| {
            if !ok {
                p.push(what);
            }
        };
        check(self.worst_loss() <= LOSS_TOL, format!("a loss term is off by {:.2e} relative (tol {LOSS_TOL:e})", self.worst_loss()));
        check(self.head_norm.value <= NORM_TOL, format!("head gradient norm {} off by {:.2e}", self.head_norm.name, self.head_norm.value));
        check(self.backbone_norm.value <= NORM_TOL, format!("RGB/fusion/FPN gradient norm {} off by {:.2e}", self.backbone_norm.name, self.backbone_norm.value));
        check(self.depth_norm.value <= DEPTH_BRANCH_NORM_TOL, format!("depth-branch gradient norm {} off by {:.2e}", self.depth_norm.name, self.depth_norm.value));
        if let Some(e) = self.depth_stem_grad {
            check(e <= DEPTH_STEM_GRAD_TOL, format!("the depth stem gradient is off by {e:.2e}"));
        }
        check(self.worst_param_after() <= PARAM_TOL, format!("a parameter after the step is off by {:.2e}", self.worst_param_after()));
        check(self.with_gradient > 0, "no gradient was compared".into());
        p
    }

    pub fn table(&self) -> String {
        let mut s = String::new();
        for (n, v, r, e) in &self.losses {
            let _ = writeln!(s, "loss {n:<24} ours {v:<14.8e} ref {r:<14.8e} rel {e:.2e}");
        }
        let _ = writeln!(s, "loss {:<24} ours {:<14.8e} ref {:<14.8e}", "total", self.total.0, self.total.1);
        for t in &self.tensors {
            let _ = writeln!(s, "{t}");
        }
        let _ = writeln!(
            s,
            "gradient norms: {} tensors; worst head {:.2e} ({}); RGB/fusion/FPN {:.2e} ({}); depth branch {:.2e} ({})",
            self.with_gradient, self.head_norm.value, self.head_norm.name, self.backbone_norm.value, self.backbone_norm.name, self.depth_norm.value, self.depth_norm.name
        );
        for (n, e) in &self.grads {
            let _ = writeln!(s, "grad {n:<62} max|Δ|/max|ref| {e:.2e}");
        }
        for (n, e, m) in &self.after {
            let _ = writeln!(s, "after SGD {n:<57} param {e:.2e}  momentum max|Δ| {m:.2e}");
        }
        let _ = writeln!(s, "{} frozen tensors unchanged by the step", self.frozen_unchanged);
        let problems = self.problems();
        let _ = writeln!(s, "{}", if problems.is_empty() { "step matches".to_string() } else { format!("FAIL: {}", problems.join("; ")) });
        s
    }
}

/// The weights of a model fixture: `model_final.pth`, or its weight recipe.
pub fn model_weights(dir: &Path) -> Result<HashMap<String, Tensor>> {
    let pth = dir.join("model_final.pth");
    let state = if !pth.is_file() && crate::recipe::has_recipe(dir) { crate::recipe::load_recipe_state_dict(dir)? } else { uoais::checkpoint::load_state_dict(&pth)? };
    Ok(state.into_iter().collect())
}

/// One step of the model in `model_dir` on the step fixture `step_dir`. With
/// `reference_proposals` the fixture's RPN proposals replace ours (removes proposal jitter).
pub fn run_train_step(step_dir: &Path, model_dir: &Path, reference_proposals: bool) -> Result<StepReport> {
    run_train_step_on(step_dir, model_dir, reference_proposals, &Device::Cpu)
}

/// [`run_train_step`] with the parameters (and so the whole step) on `device`.
pub fn run_train_step_on(step_dir: &Path, model_dir: &Path, reference_proposals: bool, device: &Device) -> Result<StepReport> {
    let fx = StepFixture::open(step_dir)?;
    let cfg = fx.config().with_context(|| format!("the step fixture {}", step_dir.display()))?;
    let store = Arc::new(ParamStore::new(model_weights(model_dir)?, &cfg, None, device));
    let mut model = UoaisTrainModel::load(&cfg, var_builder(store.clone()))?;
    model.sampling = SamplingMode::Identity;
    let sample = fx.sample()?;
    let overrides = StepOverrides { proposals: reference_proposals.then(|| fx.proposals().map(|p| vec![p])).transpose()? };
    let mut trace = Trace::on();
    let losses = model.forward_train(&[sample], &mut seeded(0, 0), &overrides, &mut trace)?;
    let total = losses.total()?;
    let grads = total.backward()?;
    let mut report = StepReport::default();

    let (reference, ref_total) = fx.losses()?;
    for ((n, v), (rn, r)) in losses.values()?.iter().zip(&reference) {
        ensure!(n == rn, "loss order: {n} vs {rn}");
        report.losses.push((n.clone(), *v as f64, *r, rel(*v as f64, *r)));
    }
    report.total = (total.to_scalar::<f32>()? as f64, ref_total);
    for name in ["rpn.proposals.boxes", "roi.sampled.boxes", "roi.box.class_logits", "roi.visible.logits", "roi.occlusion.logits"] {
        let Some(ours) = trace.get(name) else { continue };
        if fx.raw(name).is_err() {
            continue;
        }
        let c = compare(name, ours, &fx.tensor(name)?, 2e-4)?;
        report.tensors.push(format!("{c} (information)"));
    }

    let params = store.trainable();
    for (n, reference) in &fx.grad_norms()? {
        let Some(p) = params.iter().find(|p| &p.name == n) else {
            ensure!(reference.is_none(), "{n}: the reference has a gradient but it is not trainable here");
            continue;
        };
        match (grads.get(p.var.as_tensor()), reference) {
            (None, None) => {}
            (Some(g), Some(r)) => {
                report.with_gradient += 1;
                let ours = g.to_dtype(DType::F64)?.sqr()?.sum_all()?.to_scalar::<f64>()?.sqrt();
                let e = rel(ours, *r);
                let group = if n.starts_with("backbone.bottom_up_depth.") {
                    &mut report.depth_norm
                } else if n.starts_with("backbone.") {
                    &mut report.backbone_norm
                } else {
                    &mut report.head_norm
                };
                group.add(e, n);
            }
            (g, r) => bail!("{n}: gradient present here {} vs reference {}", g.is_some(), r.is_some()),
        }
    }
    for n in fx.grad_names() {
        let p = params.iter().find(|p| p.name == n).with_context(|| format!("{n} not trainable"))?;
        let g = grads.get(p.var.as_tensor()).with_context(|| format!("{n}: no gradient"))?;
        let c = compare(&format!("grad.{n}"), g, &fx.grad(&n)?, 0.0)?;
        let e = c.max_abs_diff / c.max_abs_ref.max(1e-30);
        if n == DEPTH_STEM {
            report.depth_stem_grad = Some(e);
        }
        report.grads.push((n, e));
    }

    let lr = WarmupMultiStepLr::new(&cfg.solver)?.lr(0);
    let mut sgd = Sgd::new(params.clone(), &cfg.solver)?;
    sgd.step(&grads, lr)?;
    for n in fx.grad_names() {
        let p = params.iter().find(|p| p.name == n).context("trainable")?;
        let c = compare(&n, p.var.as_tensor(), &fx.tensor(&format!("param_after.{n}"))?, 0.0)?;
        let e = c.max_abs_diff / c.max_abs_ref.max(PARAM_SCALE_FLOOR);
        let momentum = sgd.momentum_of(&n).with_context(|| format!("{n}: no momentum after the step"))?;
        let m = compare(&n, momentum, &fx.tensor(&format!("momentum_after.{n}"))?, 0.0)?;
        report.after.push((n, e, m.max_abs_diff));
    }
    // Tensors the fixture stores after the step that are not trainable here must not move.
    let state = store.state_dict();
    for name in fx.tensors.keys().filter_map(|k| k.strip_prefix("param_after.")) {
        if params.iter().any(|p| p.name == name) {
            continue;
        }
        let w = state.get(name).with_context(|| format!("{name} is not part of the model"))?;
        let c = compare(name, w, &fx.tensor(&format!("param_after.{name}"))?, 0.0)?;
        ensure!(c.max_abs_diff == 0.0, "frozen {name} changed by {:.2e}", c.max_abs_diff);
        report.frozen_unchanged += 1;
    }
    Ok(report)
}

/// |a − b| / |b|.
fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-30)
}
