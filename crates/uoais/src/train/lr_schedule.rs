//! detectron2 `WarmupMultiStepLR` (an `LRMultiplier` over fvcore's `CompositeParamScheduler`
//! of a linear/constant warm-up and a `MultiStepParamScheduler`), TRAINING.md §8.

use crate::config::SolverConfig;
use anyhow::{bail, Result};

/// fvcore's `WHERE_EPSILON`.
const WHERE_EPSILON: f64 = 1e-6;

#[derive(Debug, Clone, PartialEq)]
pub struct WarmupMultiStepLr {
    base_lr: f64,
    max_iter: usize,
    /// `SOLVER.STEPS` that are ≤ MAX_ITER (detectron2 drops the others with a warning).
    steps: Vec<usize>,
    gamma: f64,
    warmup_factor: f64,
    /// Warm-up length as a fraction of the run, min(WARMUP_ITERS / MAX_ITER, 1).
    warmup_length: f64,
    linear: bool,
}

impl WarmupMultiStepLr {
    pub fn new(cfg: &SolverConfig) -> Result<Self> {
        if cfg.max_iter == 0 {
            bail!("SOLVER.MAX_ITER must be positive");
        }
        let linear = match cfg.warmup_method.as_str() {
            "linear" => true,
            "constant" => false,
            m => bail!("SOLVER.WARMUP_METHOD `{m}` is not one of linear, constant"),
        };
        let steps: Vec<usize> = cfg.steps.iter().copied().filter(|&s| s <= cfg.max_iter).collect();
        if steps.windows(2).any(|w| w[0] >= w[1]) {
            bail!("SOLVER.STEPS {:?} must be strictly increasing", cfg.steps);
        }
        Ok(WarmupMultiStepLr {
            base_lr: cfg.base_lr,
            max_iter: cfg.max_iter,
            steps,
            gamma: cfg.gamma,
            warmup_factor: cfg.warmup_factor,
            warmup_length: (cfg.warmup_iters as f64 / cfg.max_iter as f64).min(1.0),
            linear,
        })
    }

    fn multistep(&self, where_: f64) -> f64 {
        let epoch = ((where_ + WHERE_EPSILON) * self.max_iter as f64) as usize;
        let k = self.steps.partition_point(|&s| s <= epoch);
        self.gamma.powi(k as i32)
    }

    /// The multiplier at fraction `where_` of the run.
    fn multiplier(&self, where_: f64) -> f64 {
        if where_ + WHERE_EPSILON > self.warmup_length {
            return self.multistep(where_);
        }
        let start = self.warmup_factor * self.multistep(0.0);
        if !self.linear {
            return start;
        }
        let end = self.multistep(self.warmup_length);
        let w = where_ / self.warmup_length;
        w * end + (1.0 - w) * start
    }

    /// The learning rate of iteration `iter` (0-based), evaluated before its step.
    pub fn lr(&self, iter: usize) -> f64 {
        self.base_lr * self.multiplier(iter as f64 / self.max_iter as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::presets;

    #[test]
    fn official_schedule_table() {
        let s = WarmupMultiStepLr::new(&presets::rgbd().solver).unwrap();
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1e-30);
        assert!(close(s.lr(0), 1.25e-6));
        assert!(close(s.lr(2500), 0.00125 * (0.001 + 0.999 * 0.5)));
        assert!(close(s.lr(4999), 0.00125 * (0.001 + 0.999 * 4999.0 / 5000.0)));
        assert!(close(s.lr(5000), 0.00125));
        assert!(close(s.lr(59999), 0.00125));
        assert!(close(s.lr(60000), 0.000125));
        assert!(close(s.lr(79999), 0.000125));
        assert!(close(s.lr(80000), 0.0000125));
        assert!(close(s.lr(89999), 0.0000125));
    }

    #[test]
    fn short_runs_clamp_the_warmup_and_drop_late_steps() {
        // the fixtures' MAX_ITER 2: warm-up over the whole run, no steps (summary.json lr values)
        let s = WarmupMultiStepLr::new(&presets::tiny_rgbd().solver).unwrap();
        assert!((s.lr(0) - 1.25e-6).abs() < 1e-18);
        assert!((s.lr(1) - 0.000625625).abs() < 1e-15);
    }
}
