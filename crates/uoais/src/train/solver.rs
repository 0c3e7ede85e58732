//! SGD with momentum, weight decay and per-parameter gradient clipping, as detectron2's
//! `build_optimizer` + `maybe_add_gradient_clipping` wrap torch's SGD (TRAINING.md §8).

use crate::config::SolverConfig;
use anyhow::{bail, ensure, Context, Result};
use candle_core::{backprop::GradStore, DType, Tensor, Var};
use std::collections::HashMap;

/// `SOLVER.CLIP_GRADIENTS`, applied to each parameter's gradient separately.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GradClip {
    /// Clamp every element to [−v, v].
    Value(f64),
    /// Rescale a gradient whose `norm_type` norm exceeds `max_norm` (torch `clip_grad_norm_`).
    Norm { max_norm: f64, norm_type: f64 },
}

impl GradClip {
    pub fn from_config(cfg: &SolverConfig) -> Result<Option<Self>> {
        if !cfg.clip_gradients {
            return Ok(None);
        }
        Ok(Some(match cfg.clip_type.as_str() {
            "value" => GradClip::Value(cfg.clip_value),
            "norm" => GradClip::Norm { max_norm: cfg.clip_value, norm_type: cfg.norm_type },
            t => bail!("SOLVER.CLIP_GRADIENTS.CLIP_TYPE `{t}` is not one of value, norm"),
        }))
    }

    fn apply(&self, g: &Tensor) -> Result<Tensor> {
        match *self {
            GradClip::Value(v) => Ok(g.clamp(-v as f32, v as f32)?),
            GradClip::Norm { max_norm, norm_type } => {
                let gd = g.to_dtype(DType::F64)?;
                let total = if norm_type.is_infinite() {
                    gd.abs()?.flatten_all()?.max(0)?.to_scalar::<f64>()?
                } else {
                    gd.abs()?.powf(norm_type)?.sum_all()?.to_scalar::<f64>()?.powf(1.0 / norm_type)
                };
                let coef = (max_norm / (total + 1e-6)).min(1.0);
                Ok(g.affine(coef, 0.0)?)
            }
        }
    }
}

/// One trainable tensor.
#[derive(Debug, Clone)]
pub struct Param {
    pub name: String,
    pub var: Var,
}

/// What one step did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepReport {
    pub updated: usize,
    /// Parameters without a gradient (unused in this forward): untouched, no weight decay.
    pub skipped: usize,
}

/// torch SGD (dampening 0) with the clipping of detectron2 applied right before it.
#[derive(Debug)]
pub struct Sgd {
    params: Vec<Param>,
    momentum_buffers: Vec<Option<Tensor>>,
    momentum: f64,
    weight_decay: f64,
    nesterov: bool,
    clip: Option<GradClip>,
}

impl Sgd {
    pub fn new(params: Vec<Param>, cfg: &SolverConfig) -> Result<Self> {
        if cfg.bias_lr_factor != 1.0 {
            bail!("SOLVER.BIAS_LR_FACTOR {} != 1 is not supported (one parameter group)", cfg.bias_lr_factor);
        }
        let n = params.len();
        Ok(Sgd {
            params,
            momentum_buffers: vec![None; n],
            momentum: cfg.momentum,
            weight_decay: cfg.weight_decay,
            nesterov: cfg.nesterov,
            clip: GradClip::from_config(cfg)?,
        })
    }

    pub fn params(&self) -> &[Param] {
        &self.params
    }

    /// One update from the gradients of a backward pass.
    pub fn step(&mut self, grads: &GradStore, lr: f64) -> Result<StepReport> {
        self.step_with(|p| grads.get(p.var.as_tensor()).cloned(), lr)
    }

    /// One update with gradients supplied by `grad_of` (`None`: parameter got no gradient).
    pub fn step_with(&mut self, grad_of: impl Fn(&Param) -> Option<Tensor>, lr: f64) -> Result<StepReport> {
        let mut report = StepReport::default();
        for (p, buf) in self.params.iter().zip(self.momentum_buffers.iter_mut()) {
            let Some(g) = grad_of(p) else {
                report.skipped += 1;
                continue;
            };
            ensure!(g.dims() == p.var.dims(), "{}: gradient shape {:?} vs parameter {:?}", p.name, g.dims(), p.var.dims());
            let g = match &self.clip {
                Some(c) => c.apply(&g)?,
                None => g,
            };
            let w = p.var.as_tensor().detach();
            let mut d_p = if self.weight_decay != 0.0 { (g + w.affine(self.weight_decay, 0.0)?)? } else { g };
            if self.momentum != 0.0 {
                let b = match buf.take() {
                    None => d_p.clone(),
                    Some(b) => (b.affine(self.momentum, 0.0)? + &d_p)?,
                };
                d_p = if self.nesterov { (d_p + b.affine(self.momentum, 0.0)?)? } else { b.clone() };
                *buf = Some(b);
            }
            p.var.set(&(w - d_p.affine(lr, 0.0)?)?)?;
            report.updated += 1;
        }
        Ok(report)
    }

    /// Momentum buffers by parameter name (for checkpoints); parameters never updated have none.
    pub fn momentum_state(&self) -> HashMap<String, Tensor> {
        self.params
            .iter()
            .zip(&self.momentum_buffers)
            .filter_map(|(p, b)| b.as_ref().map(|b| (p.name.clone(), b.clone())))
            .collect()
    }

    /// Restores buffers saved by [`Sgd::momentum_state`]; names not in the model are an error.
    pub fn load_momentum_state(&mut self, mut state: HashMap<String, Tensor>) -> Result<()> {
        for (p, b) in self.params.iter().zip(self.momentum_buffers.iter_mut()) {
            *b = match state.remove(&p.name) {
                Some(t) => {
                    ensure!(t.dims() == p.var.dims(), "momentum of {}: shape {:?} vs {:?}", p.name, t.dims(), p.var.dims());
                    Some(t.to_device(p.var.device())?.to_dtype(p.var.dtype())?)
                }
                None => None,
            };
        }
        if let Some(extra) = state.keys().next() {
            bail!("optimizer state has a momentum buffer for `{extra}`, which is not a trainable parameter");
        }
        Ok(())
    }

    /// The buffer of one parameter.
    pub fn momentum_of(&self, name: &str) -> Option<&Tensor> {
        let i = self.params.iter().position(|p| p.name == name)?;
        self.momentum_buffers[i].as_ref()
    }
}

/// Finds a parameter by name.
pub fn param<'a>(params: &'a [Param], name: &str) -> Result<&'a Param> {
    params.iter().find(|p| p.name == name).with_context(|| format!("no trainable parameter `{name}`"))
}
