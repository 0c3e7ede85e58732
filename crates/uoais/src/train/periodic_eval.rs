//! Evaluation during training (`uoais train --eval DIR`): every `period` iterations and after
//! the last one, the current weights run through the same predictor and metrics as
//! `uoais eval --weights` (OSD / OCID layout, the official evaluation's thresholds: score 0.5,
//! ROI NMS 0.5, official quirks). Each evaluation appends one row to `OUT/eval.jsonl`: the
//! iteration (0-based, like metrics.jsonl and the checkpoint names), the timing, and the
//! dataset-level blocks of `uoais eval`'s JSON report (per-image results left out).
//!
//! The weights are only read (a separate inference model is built from their current values)
//! and inference draws no random numbers, so evaluating cannot change the training run.

use super::metrics::{append_line, keep_before};
use super::params::ParamStore;
use super::trainer::TrainHook;
use crate::config::UoaisConfig;
use crate::eval::dataset::{evaluate_dataset, Dataset, DatasetKind, EvalOptions, Sample};
use crate::eval::model_predictor::predict_sample;
use crate::eval::report::Report;
use crate::eval::Quirks;
use crate::predictor::Predictor;
use anyhow::{bail, Context, Result};
use candle_core::Device;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Name of the evaluation log in the output folder.
pub const EVAL_LOG: &str = "eval.jsonl";

/// ROI NMS threshold of the official OSD / OCID evaluation (`eval_utils.py` sets both the
/// score and the NMS threshold to 0.5).
pub const OFFICIAL_NMS_THRESH: f32 = 0.5;

pub struct PeriodicEval {
    dataset: Dataset,
    /// Evaluate after every `period`-th iteration (0: only after the last one).
    period: u64,
    /// The training config with the evaluation's thresholds.
    cfg: UoaisConfig,
    device: Device,
    log: PathBuf,
    opts: EvalOptions,
    /// Evaluations run and their total time, seconds.
    pub runs: usize,
    pub seconds: f64,
}

/// One evaluation's outcome.
pub struct EvalRow {
    pub iteration: u64,
    pub report: Report,
    pub seconds: f64,
    /// The row as written to eval.jsonl.
    pub json: Value,
}

impl PeriodicEval {
    /// Opens the evaluation dataset at `root` (OSD or OCID layout) for a model of config `cfg`.
    pub fn new(kind: DatasetKind, root: &Path, period: u64, cfg: &UoaisConfig, out_dir: &Path, device: &Device) -> Result<Self> {
        if kind == DatasetKind::Wisdom {
            bail!("evaluation during training supports the OSD and OCID layouts, not WISDOM");
        }
        let quirks = Quirks::Official;
        let dataset = Dataset::open(kind, root, None, quirks).with_context(|| format!("evaluation dataset {}", root.display()))?;
        if dataset.samples().is_empty() {
            bail!("evaluation dataset {} holds no image", root.display());
        }
        let score = kind.official_score_thresh();
        let mut cfg = cfg.clone();
        cfg.roi_heads.score_thresh_test = score as f32;
        cfg.roi_heads.nms_thresh_test = OFFICIAL_NMS_THRESH;
        Ok(PeriodicEval {
            dataset,
            period,
            cfg,
            device: device.clone(),
            log: out_dir.join(EVAL_LOG),
            opts: EvalOptions { quirks, score_thresh: Some(score), progress: false },
            runs: 0,
            seconds: 0.0,
        })
    }

    pub fn num_images(&self) -> usize {
        self.dataset.samples().len()
    }

    /// Whether the evaluation runs after the 0-based iteration `t`.
    pub fn due(&self, t: u64, max_iter: u64) -> bool {
        due(t, max_iter, self.period)
    }

    /// Evaluates the store's current weights, labelled as after iteration `t`.
    pub fn evaluate(&self, t: u64, store: &ParamStore) -> Result<EvalRow> {
        let start = Instant::now();
        let label = PathBuf::from(format!("<training weights after iteration {t}>"));
        let predictor = Predictor::from_state_dict(&self.cfg, &store.state_dict(), &label, &self.device)?;
        let mut predict = |s: &Sample| predict_sample(&predictor, s).map(|(p, _)| p);
        let report = evaluate_dataset(&self.dataset, &mut predict, &self.opts)?;
        let seconds = start.elapsed().as_secs_f64();
        let mut json = serde_json::Map::new();
        json.insert("iteration".into(), t.into());
        json.insert("seconds".into(), seconds.into());
        json.insert("score_thresh".into(), self.cfg.roi_heads.score_thresh_test.into());
        json.insert("nms_thresh".into(), self.cfg.roi_heads.nms_thresh_test.into());
        if let Value::Object(m) = report.to_json(self.opts.quirks) {
            json.extend(m.into_iter().filter(|(k, _)| k != "per_image"));
        }
        Ok(EvalRow { iteration: t, report, seconds, json: Value::Object(json) })
    }
}

/// After every `period`-th iteration (detectron2's EvalHook: `(t + 1) % period == 0`) and
/// after the last; `period` 0: after the last only.
fn due(t: u64, max_iter: u64, period: u64) -> bool {
    let done = t + 1;
    done == max_iter || (period > 0 && done.is_multiple_of(period))
}

/// `P/R/F` (percent) of the mean metrics in the official key order (F, P, R, boundary F, P, R, …).
fn prf(mean: &[f64; 10]) -> String {
    let p = |i: usize| mean[i] * 100.0;
    format!("overlap P/R/F {:.1}/{:.1}/{:.1}, boundary P/R/F {:.1}/{:.1}/{:.1}", p(1), p(2), p(0), p(4), p(5), p(3))
}

/// The stderr summary of one evaluation.
pub fn summary(row: &EvalRow, max_iter: u64) -> String {
    let n = match &row.report {
        Report::Osd { images, .. } | Report::Ocid { images, .. } => images.len(),
        Report::Wisdom { images, .. } => *images,
    };
    let mut s = format!("eval after {}/{max_iter} iterations ({n} images, {:.1} s):", row.iteration + 1, row.seconds);
    match &row.report {
        Report::Osd { visible, amodal, .. } => {
            s += &format!(" visible {}", prf(&visible.mean()));
            if let Some(a) = amodal {
                s += &format!("; amodal {}; occlusion accuracy {:.1}%", prf(&a.mean()), a.counts.rates().occ_cls_acc);
            }
        }
        Report::Ocid { visible, .. } => s += &format!(" visible {}", prf(&visible.mean())),
        Report::Wisdom { .. } => {}
    }
    s
}

impl TrainHook for PeriodicEval {
    fn begin(&mut self, start: u64) -> Result<()> {
        let iteration = |v: &Value| v.get("iteration").and_then(Value::as_u64).unwrap_or(u64::MAX);
        keep_before::<Value>(&self.log, start, iteration, "an evaluation row")?;
        Ok(())
    }

    fn after_iteration(&mut self, t: u64, max_iter: u64, store: &ParamStore) -> Result<()> {
        if !self.due(t, max_iter) {
            return Ok(());
        }
        let row = self.evaluate(t, store).with_context(|| format!("evaluation after iteration {t}"))?;
        append_line(&self.log, &row.json)?;
        self.runs += 1;
        self.seconds += row.seconds;
        eprintln!("{}", summary(&row, max_iter));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::due;

    #[test]
    fn evaluates_every_period_and_after_the_last_iteration() {
        let at = |max: u64, period: u64| (0..max).filter(|&t| due(t, max, period)).collect::<Vec<_>>();
        assert_eq!(at(10, 4), [3, 7, 9]);
        assert_eq!(at(8, 4), [3, 7]);
        assert_eq!(at(5, 0), [4]);
        assert_eq!(at(3, 1), [0, 1, 2]);
    }
}
