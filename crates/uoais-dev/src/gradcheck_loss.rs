//! The whole training loss checked against central finite differences in f64: the model of a
//! model fixture runs `UoaisTrainModel::forward_train` on a step fixture with every weight an
//! f64 `Var` (activations, ROIAlign, mask targets' BCE, the box, RPN and occlusion losses all in
//! f64), and the autograd gradient of the total loss is compared with
//! `(L(θ + h) − L(θ − h)) / 2h` for the largest-gradient element of sampled trainable tensors of
//! every module.
//!
//! What is frozen so that `L` is a function of the weights alone: the proposals (the step
//! fixture's own, as `--reference-proposals`), the anchor and ROI sampling (first-k, the golden
//! step's deterministic mode) and with them the matching and every target. What this covers
//! beyond the module check ([`crate::gradcheck`]): the losses themselves, the target paths
//! (mask targets crop-and-resized from the GT, box deltas, anchor labels), the batch-level F_B
//! indexing of training, the GT-appended proposals and everything in between as one graph.

use crate::gradcheck::{f64_varmap, ModuleResult, Sample};
use crate::parity::step_fixture::StepFixture;
use crate::parity::train_step::model_weights;
use anyhow::{ensure, Context, Result};
use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use std::path::Path;
use uoais::config::UoaisConfig;
use uoais::train::model_train::{SamplingMode, StepOverrides, UoaisTrainModel};
use uoais::train::rng::seeded;
use uoais::util::trace::Trace;

/// Central-difference step. The objective is one scalar of magnitude ~5, rounded to ~1e-15, so
/// the FD carries ≈ 1e-15 / h of noise: 1e-9 at this step, against element gradients of
/// 1e-4..1 (the largest of each tensor is sampled); a larger step crosses more ReLU /
/// smooth-L1 kinks.
pub const DEFAULT_STEP: f64 = 1e-6;

/// How many times a sample beyond [`TOLERANCE`] is retried with a ten times smaller step.
const REFINEMENTS: usize = 2;

/// The modules of the list, by state-dict prefix.
pub const MODULES: [(&str, &[&str]); 14] = [
    ("RGB stem + ResNet", &["backbone.bottom_up_rgb."]),
    ("depth stem + ResNet", &["backbone.bottom_up_depth."]),
    ("fusion layers", &["backbone.fusion_layers."]),
    ("FPN", &["backbone.fpn_"]),
    ("RPN head", &["proposal_generator.rpn_head."]),
    ("box head", &["roi_heads.box_head."]),
    ("box predictor", &["roi_heads.box_predictor."]),
    ("F_B extractor", &["roi_heads.extraction_mlc_layer"]),
    ("visible head: guidance + trunk", &["roi_heads.visible_mask_head.visible_guidance", "roi_heads.visible_mask_head.visible_mask_fcn"]),
    ("visible head: MLC + predictor", &["roi_heads.visible_mask_head.visible_mlc", "roi_heads.visible_mask_head.deconv", "roi_heads.visible_mask_head.predictor"]),
    ("amodal head: guidance + trunk", &["roi_heads.amodal_mask_head.amodal_guidance", "roi_heads.amodal_mask_head.amodal_mask_fcn"]),
    ("amodal head: MLC + predictor", &["roi_heads.amodal_mask_head.amodal_mlc", "roi_heads.amodal_mask_head.deconv", "roi_heads.amodal_mask_head.predictor"]),
    ("occlusion head: guidance + trunk", &["roi_heads.occ_cls_mask_head.occlusion_guidance", "roi_heads.occ_cls_mask_head._occ_cls_fcn"]),
    ("occlusion head: MLC + predictor", &["roi_heads.occ_cls_mask_head.occ_cls__mlc", "roi_heads.occ_cls_mask_head.deconv", "roi_heads.occ_cls_mask_head.predictor"]),
];

/// The check's outcome: per module the samples, plus the loss it differentiated.
#[derive(Debug, Clone)]
pub struct LossCheck {
    pub total_loss: f64,
    pub losses: Vec<(String, f64)>,
    pub modules: Vec<ModuleResult>,
}

/// Runs the check with at most `tensors_per_module` trainable tensors of each module (chosen
/// deterministically, spread over the module's sorted names; 0 = all of them).
pub fn run(model_dir: &Path, step_dir: &Path, tensors_per_module: usize, step: f64) -> Result<LossCheck> {
    ensure!(step > 0.0 && step.is_finite(), "finite-difference step {step}: must be positive");
    let fx = StepFixture::open(step_dir)?;
    let cfg = fx.config().with_context(|| format!("the step fixture {}", step_dir.display()))?;
    let varmap = f64_varmap(&model_weights(model_dir)?)?;
    let overrides = StepOverrides { proposals: Some(vec![fx.proposals()?]) };
    let batch = [fx.sample()?];
    let vb = VarBuilder::from_varmap(&varmap, DType::F64, &Device::Cpu);
    let loss_at = |cfg: &UoaisConfig| -> Result<(Tensor, Vec<(String, f64)>)> {
        // Rebuilt at every evaluation: loading folds FrozenBN and scales into derived tensors.
        let mut model = UoaisTrainModel::load(cfg, vb.clone())?;
        model.sampling = SamplingMode::Identity;
        let d = model.forward_train(&batch, &mut seeded(0, 0), &overrides, &mut Trace::off())?;
        let parts = d.terms.iter().map(|(n, t)| Ok((n.clone(), t.to_scalar::<f64>()?))).collect::<Result<Vec<_>>>()?;
        Ok((d.total()?, parts))
    };
    let (total, losses) = loss_at(&cfg)?;
    ensure!(total.dtype() == DType::F64, "the loss is {:?}, not f64", total.dtype());
    let grads = total.backward()?;
    let trainable: Vec<String> = fx.grad_norms()?.into_iter().filter(|(_, g)| g.is_some()).map(|(n, _)| n).collect();
    let vars = varmap.data().lock().expect("var map").clone();
    let mut modules = Vec::new();
    for (module, prefixes) in MODULES {
        let mut names: Vec<&String> = trainable.iter().filter(|n| prefixes.iter().any(|p| n.starts_with(p))).collect();
        if names.is_empty() {
            continue;
        }
        names.sort();
        let names = spread(&names, tensors_per_module);
        let mut samples = Vec::new();
        let mut scale: f64 = 0.0;
        for name in &names {
            let var = vars.get(*name).with_context(|| format!("{name} is not a variable"))?;
            let grad = grads.get(var.as_tensor()).with_context(|| format!("{name}: no gradient"))?.flatten_all()?.to_vec1::<f64>()?;
            scale = grad.iter().fold(scale, |m, g| m.max(g.abs()));
            let index = (0..grad.len()).max_by(|&a, &b| grad[a].abs().total_cmp(&grad[b].abs())).unwrap_or(0);
            let original = var.as_tensor().flatten_all()?.to_vec1::<f64>()?;
            let at = |delta: f64| -> Result<Vec<f64>> {
                let mut v = original.clone();
                v[index] += delta;
                var.set(&Tensor::from_vec(v, var.as_tensor().shape(), &Device::Cpu)?)?;
                Ok(loss_at(&cfg)?.1.into_iter().map(|(_, l)| l).collect())
            };
            let fd_at = |h: f64| -> Result<f64> {
                let (plus, minus) = (at(h)?, at(-h)?);
                // Term by term: a term the parameter does not reach cancels exactly, and each
                // difference is rounded at its own term's magnitude, not at the total's.
                Ok(plus.iter().zip(&minus).map(|(p, m)| p - m).sum::<f64>() / (2.0 * h))
            };
            // A kink (ReLU, smooth L1) within ±h of an activation the weight moves makes an FD
            // error that shrinks with h; a wrong gradient does not. So a sample that misses the
            // tolerance is retried at h/10 and h/100 (rounding noise ~1e-15/h stays far below).
            let mut h = step;
            let mut sample = Sample { tensor: (*name).clone(), index, autograd: grad[index], finite_difference: fd_at(h)?, step: h };
            for _ in 0..REFINEMENTS {
                if sample.rel_error(0.0) <= TOLERANCE {
                    break;
                }
                h /= 10.0;
                sample.finite_difference = fd_at(h)?;
                sample.step = h;
            }
            var.set(&Tensor::from_vec(original, var.as_tensor().shape(), &Device::Cpu)?)?;
            samples.push(sample);
        }
        modules.push(ModuleResult { module, tensors: names.len(), samples, scale });
    }
    Ok(LossCheck { total_loss: total.to_scalar::<f64>()?, losses, modules })
}

/// At most `k` of `names`, evenly spread (first and last included); all of them for `k` = 0.
fn spread<'a>(names: &[&'a String], k: usize) -> Vec<&'a String> {
    let n = names.len();
    if k == 0 || k >= n {
        return names.to_vec();
    }
    if k == 1 {
        return vec![names[0]];
    }
    (0..k).map(|i| names[i * (n - 1) / (k - 1)]).collect()
}

/// Worst relative error allowed per module (see [`DEFAULT_STEP`]: FD noise ≈ 1e-9 absolute on
/// gradients ≥ 1e-4; kink crossings, where the objective is not differentiable within ±h, are
/// the remaining source and show as isolated large errors).
pub const TOLERANCE: f64 = 1e-4;

impl LossCheck {
    /// Modules whose worst element exceeds [`TOLERANCE`].
    pub fn problems(&self) -> Vec<String> {
        self.modules
            .iter()
            .filter(|m| !(m.worst_error() <= TOLERANCE))
            .map(|m| format!("{}: worst relative error {:.2e}", m.module, m.worst_error()))
            .collect()
    }
}

/// The loss terms, then one row per module.
pub fn table(c: &LossCheck) -> String {
    let mut s = format!("whole training loss (f64): {:.12}\n", c.total_loss);
    for (n, v) in &c.losses {
        s.push_str(&format!("  {n:<20} {v:.12}\n"));
    }
    s.push('\n');
    s.push_str(&crate::gradcheck::table(&c.modules));
    s
}
