//! How far the f32 training step's gradients sit from the exact (f64) gradients of the same
//! step: per trainable tensor, |‖g₃₂‖ − ‖g₆₄‖| / ‖g₆₄‖, worst per module.
//!
//! The f32 step is the real training path (parameter store, the training conv op with its
//! reference f64 sums in the backbone and FPN, f32 ROI heads); the f64 step is the same code
//! with every weight an f64 `Var` (see [`crate::gradcheck_loss`], whose finite differences show
//! the f64 gradients exact). Proposals are frozen to the f64 run's, sampling is first-k, so
//! both steps see the same ROIs and targets: what remains is rounding, amplified wherever a
//! ReLU input or a smooth-L1 argument sits within rounding of its kink. Two f32 implementations
//! (ours and the reference) can each be this far from exact, in different directions — an
//! upper estimate of the spread between them that needs no reference run.

use crate::gradcheck::f64_varmap;
use crate::gradcheck_loss::MODULES;
use anyhow::{ensure, Context, Result};
use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use std::collections::HashMap;
use std::sync::Arc;
use uoais::config::UoaisConfig;
use uoais::modeling::proposal_generator::Proposals;
use uoais::train::mapper::TrainSample;
use uoais::train::model_train::{SamplingMode, StepOverrides, UoaisTrainModel};
use uoais::train::params::{is_trainable, var_builder, ParamStore};
use uoais::train::rng::seeded;
use uoais::util::trace::Trace;

/// One module's worst tensor.
#[derive(Debug, Clone)]
pub struct ModuleSpread {
    pub module: &'static str,
    pub tensors: usize,
    pub worst: f64,
    pub worst_tensor: String,
}

/// The spread of one step (one image).
#[derive(Debug, Clone)]
pub struct StepSpread {
    pub modules: Vec<ModuleSpread>,
    /// Largest relative difference of a loss term.
    pub worst_loss: f64,
}

impl StepSpread {
    pub fn worst(&self) -> f64 {
        self.modules.iter().map(|m| m.worst).fold(0.0, f64::max)
    }
}

fn norms(grads: &candle_core::backprop::GradStore, vars: &[(String, Tensor)]) -> Result<HashMap<String, f64>> {
    let mut out = HashMap::new();
    for (name, t) in vars {
        if let Some(g) = grads.get(t) {
            out.insert(name.clone(), g.to_dtype(DType::F64)?.sqr()?.sum_all()?.to_scalar::<f64>()?.sqrt());
        }
    }
    Ok(out)
}

/// The exact step: loss values, gradient norms per tensor, and the proposals it used.
fn f64_step(
    cfg: &UoaisConfig,
    weights: &HashMap<String, Tensor>,
    batch: &[TrainSample],
    proposals: Option<Proposals>,
) -> Result<(Vec<(String, f32)>, HashMap<String, f64>, Proposals)> {
    let varmap = f64_varmap(weights)?;
    let mut model = UoaisTrainModel::load(cfg, VarBuilder::from_varmap(&varmap, DType::F64, &Device::Cpu))?;
    model.sampling = SamplingMode::Identity;
    let mut trace = Trace::on();
    let overrides = StepOverrides { proposals: proposals.clone().map(|p| vec![p]) };
    let losses = model.forward_train(batch, &mut seeded(0, 0), &overrides, &mut trace)?;
    let proposals = match proposals {
        Some(p) => p,
        None => {
            let boxes = trace.get("rpn.proposals.boxes").context("no proposals traced")?.to_dtype(DType::F32)?.to_vec2::<f32>()?;
            let logits = trace.get("rpn.proposals.objectness_logits").context("no proposal logits traced")?.to_dtype(DType::F32)?.to_vec1::<f32>()?;
            Proposals { boxes: boxes.into_iter().map(|r| [r[0], r[1], r[2], r[3]]).collect(), objectness_logits: logits }
        }
    };
    let grads = losses.total()?.backward()?;
    let vars: Vec<(String, Tensor)> = varmap.data().lock().expect("var map").iter().map(|(n, v)| (n.clone(), v.as_tensor().clone())).collect();
    Ok((losses.values()?, norms(&grads, &vars)?, proposals))
}

fn compare(cfg: &UoaisConfig, exact: (&[(String, f32)], &HashMap<String, f64>), other: (&[(String, f32)], &HashMap<String, f64>)) -> Result<StepSpread> {
    ensure!(exact.0.len() == other.0.len(), "loss terms differ: {:?} vs {:?}", exact.0, other.0);
    let worst_loss = exact.0.iter().zip(other.0).map(|((_, a), (_, b))| ((a - b) / a).abs() as f64).fold(0.0, f64::max);
    let mut modules = Vec::new();
    for (module, prefixes) in MODULES {
        let mut spread = ModuleSpread { module, tensors: 0, worst: 0.0, worst_tensor: String::new() };
        for (name, &e) in exact.1 {
            if !prefixes.iter().any(|p| name.starts_with(p)) || !is_trainable(name, cfg) || e == 0.0 {
                continue;
            }
            let Some(&o) = other.1.get(name) else { continue };
            spread.tensors += 1;
            let d = (o - e).abs() / e;
            if d > spread.worst {
                spread.worst = d;
                spread.worst_tensor = name.clone();
            }
        }
        if spread.tensors > 0 {
            modules.push(spread);
        }
    }
    Ok(StepSpread { modules, worst_loss })
}

/// On one image: (f32 training step vs exact, exact with every weight multiplied by
/// 1 + 1e-7·u (u uniform in [−1, 1], about an f32 rounding; a stream per tensor name, so runs
/// repeat) vs exact). `proposals` freezes the
/// ROI candidates (`None`: the exact model's own training-time proposals).
pub fn measure(cfg: &UoaisConfig, weights: &HashMap<String, Tensor>, sample: &TrainSample, proposals: Option<Proposals>) -> Result<(StepSpread, StepSpread)> {
    let batch = [sample.clone()];
    let (l64, n64, proposals) = f64_step(cfg, weights, &batch, proposals)?;
    let overrides = StepOverrides { proposals: Some(vec![proposals.clone()]) };
    // f32: the training path.
    let store = Arc::new(ParamStore::new(weights.clone(), cfg, None, &Device::Cpu));
    let mut m32 = UoaisTrainModel::load(cfg, var_builder(store.clone()))?;
    m32.sampling = SamplingMode::Identity;
    let l32 = m32.forward_train(&batch, &mut seeded(0, 0), &overrides, &mut Trace::off())?;
    let g32 = l32.total()?.backward()?;
    let vars32: Vec<(String, Tensor)> = store.trainable().into_iter().map(|p| (p.name, p.var.as_tensor().clone())).collect();
    let n32 = norms(&g32, &vars32)?;
    let f32_spread = compare(cfg, (&l64, &n64), (&l32.values()?, &n32))?;
    // Exact, at weights one rounding away.
    let mut perturbed = HashMap::new();
    for (name, t) in weights {
        let t = if t.dtype().is_float() && is_trainable(name, cfg) {
            let n = t.elem_count() as u64;
            let u: Vec<f64> = (0..n).map(|i| crate::recipe::uniform(0x0d1f ^ crate::recipe::fnv1a64(name), i) as f64).collect();
            let u = Tensor::from_vec(u, t.shape(), t.device())?.affine(1e-7, 1.0)?;
            (t.to_dtype(DType::F64)? * u)?
        } else {
            t.clone()
        };
        perturbed.insert(name.clone(), t);
    }
    let (lp, np, _) = f64_step(cfg, &perturbed, &batch, Some(proposals))?;
    let perturbed_spread = compare(cfg, (&l64, &n64), (&lp, &np))?;
    Ok((f32_spread, perturbed_spread))
}

/// Labelled spreads (f32, then 1e-7, per step) of the model fixture `model_dir` on a golden
/// step fixture (its proposals frozen).
pub fn on_step(model_dir: &std::path::Path, step_dir: &std::path::Path) -> Result<Vec<(String, StepSpread)>> {
    let fx = crate::parity::step_fixture::StepFixture::open(step_dir)?;
    let weights = crate::parity::train_step::model_weights(model_dir)?;
    let (f32_spread, perturbed) = measure(&fx.config()?, &weights, &fx.sample()?, Some(fx.proposals()?))?;
    Ok(vec![("step f32".into(), f32_spread), ("step 1e-7".into(), perturbed)])
}

/// The same on the first `images` scenes of a UOAIS-Sim folder, mapped without augmentation
/// under the model fixture's `config.yaml` (each with the exact model's own proposals).
pub fn on_scenes(model_dir: &std::path::Path, root: &std::path::Path, images: usize) -> Result<Vec<(String, StepSpread)>> {
    use uoais::train::loader::SampleSource;
    let cfg = uoais::config::yaml::load_yaml(&model_dir.join("config.yaml"))?;
    let weights = crate::parity::train_step::model_weights(model_dir)?;
    let source = uoais::train::dataset::UoaisSimSource::open(root, "train")?;
    let mapper = uoais::train::mapper::Mapper::new(&cfg.input, false)?;
    let mut out = Vec::new();
    for i in 0..images.min(source.len()) {
        let sample = mapper.map(&source.load(i)?, &mut seeded(0, i as u64))?;
        let (f32_spread, perturbed) = measure(&cfg, &weights, &sample, None)?;
        out.extend([(format!("{i} f32"), f32_spread), (format!("{i} 1e-7"), perturbed)]);
    }
    Ok(out)
}

/// Module rows for several steps: the worst over them, and the median of the per-step worst.
pub fn table(labels: &[String], steps: &[StepSpread]) -> String {
    let mut s = format!("{:<34} {:>7}", "module", "tensors");
    for l in labels {
        s.push_str(&format!(" {l:>11}"));
    }
    s.push('\n');
    let Some(first) = steps.first() else { return s };
    for (k, m) in first.modules.iter().enumerate() {
        s.push_str(&format!("{:<34} {:>7}", m.module, m.tensors));
        for st in steps {
            s.push_str(&format!(" {:>11.2e}", st.modules.get(k).map_or(f64::NAN, |x| x.worst)));
        }
        s.push('\n');
    }
    s.push_str(&format!("{:<34} {:>7}", "worst loss term", ""));
    for st in steps {
        s.push_str(&format!(" {:>11.2e}", st.worst_loss));
    }
    s.push('\n');
    s
}
