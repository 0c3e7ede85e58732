//! Strict loading: a VarBuilder backend over a state dict that records what the model asks
//! for, so every missing, unexpected and mis-shaped name is reported at once.

use super::{CheckpointError, Misshape, StateDict};
use candle_core::{DType, Device, Shape, Tensor};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::VarBuilder;
use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};

/// What a model construction asked of a state dict.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoadReport {
    /// Names the model requested, in request order (first request only), with the shape asked for.
    pub requested: Vec<(String, Vec<usize>)>,
    /// Requested but absent from the state dict (a zero tensor was substituted).
    pub missing: Vec<String>,
    /// In the state dict but never requested (minus the ignored ones).
    pub unexpected: Vec<String>,
    /// Present with a different shape (a zero tensor was substituted).
    pub misshaped: Vec<Misshape>,
}

impl LoadReport {
    pub fn is_clean(&self) -> bool {
        self.missing.is_empty() && self.unexpected.is_empty() && self.misshaped.is_empty()
    }

    /// `Err(Mismatch)` unless the report is clean.
    pub fn into_result(self, checkpoint: &str) -> Result<(), CheckpointError> {
        if self.is_clean() {
            return Ok(());
        }
        Err(CheckpointError::Mismatch {
            checkpoint: checkpoint.to_string(),
            missing: self.missing,
            unexpected: self.unexpected,
            misshaped: self.misshaped,
        })
    }
}

#[derive(Default)]
struct Log {
    seen: BTreeSet<String>,
    report: LoadReport,
}

struct Tracking<'a> {
    state: &'a StateDict,
    log: Arc<Mutex<Log>>,
}

impl Tracking<'_> {
    fn note(&self, f: impl FnOnce(&mut Log)) {
        // A poisoned lock only means another request panicked; the log itself is still usable.
        let mut log = self.log.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut log)
    }
}

impl SimpleBackend for Tracking<'_> {
    fn get(&self, s: Shape, name: &str, _h: candle_nn::Init, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        let expected = s.dims().to_vec();
        let found = self.state.get(name);
        self.note(|log| {
            if log.seen.insert(name.to_string()) {
                log.report.requested.push((name.to_string(), expected.clone()));
                match found {
                    None => log.report.missing.push(name.to_string()),
                    Some(t) if t.dims() != expected.as_slice() => log.report.misshaped.push(Misshape {
                        name: name.to_string(),
                        expected: expected.clone(),
                        found: t.dims().to_vec(),
                    }),
                    Some(_) => {}
                }
            }
        });
        match found {
            Some(t) if t.dims() == expected.as_slice() => t.to_dtype(dtype)?.to_device(dev),
            _ => Tensor::zeros(s, dtype, dev),
        }
    }

    fn get_unchecked(&self, name: &str, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        let found = self.state.get(name);
        self.note(|log| {
            if log.seen.insert(name.to_string()) {
                let dims = found.map(|t| t.dims().to_vec()).unwrap_or_default();
                log.report.requested.push((name.to_string(), dims));
                if found.is_none() {
                    log.report.missing.push(name.to_string());
                }
            }
        });
        match found {
            Some(t) => t.to_dtype(dtype)?.to_device(dev),
            None => candle_core::bail!("cannot find tensor {name} (shape unknown, so no stand-in)"),
        }
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.state.contains_key(name)
    }
}

/// Strict loading with options: a label for messages and names that may stay unused.
pub struct StrictLoader<'a> {
    state: &'a StateDict,
    checkpoint: String,
    ignore_unexpected: Box<dyn Fn(&str) -> bool + 'a>,
    dtype: DType,
}

impl<'a> StrictLoader<'a> {
    pub fn new(state: &'a StateDict) -> Self {
        StrictLoader { state, checkpoint: "the state dict".into(), ignore_unexpected: Box::new(|_| false), dtype: DType::F32 }
    }

    /// Names the checkpoint in error messages (usually its path).
    pub fn checkpoint(mut self, label: impl Into<String>) -> Self {
        self.checkpoint = label.into();
        self
    }

    /// State-dict entries the model may leave unused (e.g. BatchNorm `num_batches_tracked`).
    pub fn ignore_unexpected(mut self, f: impl Fn(&str) -> bool + 'a) -> Self {
        self.ignore_unexpected = Box::new(f);
        self
    }

    /// The dtype the VarBuilder hands out (default f32).
    pub fn dtype(mut self, dtype: DType) -> Self {
        self.dtype = dtype;
        self
    }

    /// Builds the model and reports what did not fit, without failing on mismatches.
    pub fn build_lenient<M>(
        self,
        device: &Device,
        build: impl FnOnce(VarBuilder) -> candle_core::Result<M>,
    ) -> Result<(M, LoadReport), CheckpointError> {
        let log = Arc::new(Mutex::new(Log::default()));
        let backend = Tracking { state: self.state, log: log.clone() };
        let vb = VarBuilder::from_backend(Box::new(backend), self.dtype, device.clone());
        let built = build(vb);
        let mut report = std::mem::take(&mut log.lock().unwrap_or_else(|p| p.into_inner()).report);
        let requested: BTreeSet<&str> = report.requested.iter().map(|(n, _)| n.as_str()).collect();
        report.unexpected = self
            .state
            .keys()
            .filter(|k| !requested.contains(k.as_str()) && !(self.ignore_unexpected)(k))
            .cloned()
            .collect();
        match built {
            Ok(m) => Ok((m, report)),
            // A constructor failing on a stand-in (or an unknown shape) is reported as the mismatch.
            Err(_) if !report.missing.is_empty() || !report.misshaped.is_empty() => Err(CheckpointError::Mismatch {
                checkpoint: self.checkpoint,
                missing: report.missing,
                unexpected: report.unexpected,
                misshaped: report.misshaped,
            }),
            Err(error) => Err(CheckpointError::Build { checkpoint: self.checkpoint, error: Box::new(error) }),
        }
    }

    /// Builds the model; any missing, unexpected or mis-shaped name is an error listing them all.
    pub fn build<M>(self, device: &Device, build: impl FnOnce(VarBuilder) -> candle_core::Result<M>) -> Result<M, CheckpointError> {
        let checkpoint = self.checkpoint.clone();
        let (m, report) = self.build_lenient(device, build)?;
        report.into_result(&checkpoint)?;
        Ok(m)
    }
}

/// Builds a model from `state`; fails with [`CheckpointError::Mismatch`] listing every missing,
/// unexpected (never requested) and mis-shaped name.
pub fn build_strict<M>(
    state: &StateDict,
    device: &Device,
    build: impl FnOnce(VarBuilder) -> candle_core::Result<M>,
) -> Result<M, CheckpointError> {
    StrictLoader::new(state).build(device, build)
}

/// Builds a model from `state`, substituting zeros for what is missing or mis-shaped, and
/// returns the report instead of failing.
pub fn build_lenient<M>(
    state: &StateDict,
    device: &Device,
    build: impl FnOnce(VarBuilder) -> candle_core::Result<M>,
) -> Result<(M, LoadReport), CheckpointError> {
    StrictLoader::new(state).build_lenient(device, build)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> StateDict {
        let mut s = StateDict::new();
        s.insert("a.weight".into(), Tensor::ones((2, 3), DType::F32, &Device::Cpu).unwrap());
        s.insert("a.bias".into(), Tensor::ones(2, DType::F32, &Device::Cpu).unwrap());
        s.insert("extra".into(), Tensor::ones(1, DType::F32, &Device::Cpu).unwrap());
        s
    }

    #[test]
    fn lists_every_problem_at_once() {
        let s = state();
        let (sum, report) = build_lenient(&s, &Device::Cpu, |vb| {
            let w = vb.pp("a").get((2, 3), "weight")?;
            let b = vb.pp("a").get(3, "bias")?; // wrong shape -> zeros
            let m = vb.get((4,), "missing")?; // missing -> zeros
            (w.sum_all()? + b.sum_all()? + m.sum_all()?)?.to_scalar::<f32>()
        })
        .unwrap();
        assert_eq!(sum, 6.0);
        assert_eq!(report.missing, vec!["missing".to_string()]);
        assert_eq!(report.unexpected, vec!["extra".to_string()]);
        assert_eq!(report.misshaped, vec![Misshape { name: "a.bias".into(), expected: vec![3], found: vec![2] }]);
        assert_eq!(report.requested.len(), 3);

        let err = build_strict(&s, &Device::Cpu, |vb| vb.get((4,), "missing")).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("1 missing, 3 unexpected, 0 with a wrong shape"), "{text}");
        assert!(text.contains("a.weight") && text.contains("missing"), "{text}");
    }

    #[test]
    fn ignored_names_are_not_unexpected() {
        let s = state();
        let r = StrictLoader::new(&s)
            .ignore_unexpected(|n| n == "extra")
            .build(&Device::Cpu, |vb| Ok((vb.pp("a").get((2, 3), "weight")?, vb.pp("a").get(2, "bias")?)));
        assert!(r.is_ok());
    }

    #[test]
    fn truncates_long_lists_in_the_message() {
        let mut s = StateDict::new();
        for i in 0..30 {
            s.insert(format!("t{i:02}"), Tensor::zeros(1, DType::F32, &Device::Cpu).unwrap());
        }
        let err = StrictLoader::new(&s).checkpoint("x.pth").build(&Device::Cpu, |_vb| Ok(())).unwrap_err();
        let text = err.to_string();
        assert!(text.starts_with("x.pth does not fit the model: 0 missing, 30 unexpected"), "{text}");
        assert!(text.contains("t19") && !text.contains("t20") && text.contains("... and 10 more"), "{text}");
    }
}
