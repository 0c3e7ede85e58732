//! A VarBuilder backend without a checkpoint: hands out zeros or deterministic pseudo-random
//! tensors of whatever shape is asked for, and records the requests. Used to list a model's
//! state dict and to benchmark with random weights.

use candle_core::{DType, Device, Shape, Tensor};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::VarBuilder;
use rand::distributions::{Distribution, Uniform};
use rand::SeedableRng;
use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};

/// What the recorder fills tensors with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fill {
    Zeros,
    /// Uniform in ±1/sqrt(fan_in) (fan_in = product of all dims but the first), except
    /// `running_var` and norm `weight`s, uniform in [0.5, 1.5] so FrozenBN stays finite and
    /// non-trivial. Values depend only on `seed` and the tensor name.
    Random { seed: u64 },
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RequestedTensor {
    pub name: String,
    pub shape: Vec<usize>,
}

#[derive(Default)]
struct Log {
    seen: BTreeSet<String>,
    order: Vec<RequestedTensor>,
}

/// The recording backend; clone-cheap (the log is shared).
#[derive(Clone)]
pub struct ShapeRecorder {
    fill: Fill,
    log: Arc<Mutex<Log>>,
}

impl ShapeRecorder {
    pub fn new(fill: Fill) -> Self {
        ShapeRecorder { fill, log: Arc::default() }
    }

    /// A VarBuilder (f32) over this recorder.
    pub fn var_builder(&self, device: &Device) -> VarBuilder<'static> {
        VarBuilder::from_backend(Box::new(self.clone()), DType::F32, device.clone())
    }

    /// Every distinct name requested so far, in first-request order.
    pub fn requested(&self) -> Vec<RequestedTensor> {
        self.log.lock().unwrap_or_else(|p| p.into_inner()).order.clone()
    }

    fn make(&self, shape: &Shape, name: &str) -> candle_core::Result<Tensor> {
        match self.fill {
            Fill::Zeros => Tensor::zeros(shape, DType::F32, &Device::Cpu),
            Fill::Random { seed } => {
                let dims = shape.dims();
                let n = shape.elem_count();
                let (lo, hi) = if name.ends_with("running_var") || (name.contains("norm") && name.ends_with("weight")) {
                    (0.5f32, 1.5f32)
                } else {
                    let fan_in: usize = dims.iter().skip(1).product::<usize>().max(1);
                    let b = 1.0 / (fan_in as f32).sqrt();
                    (-b, b)
                };
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ fnv1a(name));
                let dist = Uniform::new_inclusive(lo, hi);
                let data: Vec<f32> = (0..n).map(|_| dist.sample(&mut rng)).collect();
                Tensor::from_vec(data, dims, &Device::Cpu)
            }
        }
    }
}

/// Stable across runs and Rust versions (unlike `DefaultHasher`).
fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf29ce484222325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100000001b3))
}

impl SimpleBackend for ShapeRecorder {
    fn get(&self, s: Shape, name: &str, _h: candle_nn::Init, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        {
            let mut log = self.log.lock().unwrap_or_else(|p| p.into_inner());
            if log.seen.insert(name.to_string()) {
                log.order.push(RequestedTensor { name: name.to_string(), shape: s.dims().to_vec() });
            }
        }
        self.make(&s, name)?.to_dtype(dtype)?.to_device(dev)
    }

    fn get_unchecked(&self, name: &str, _dtype: DType, _dev: &Device) -> candle_core::Result<Tensor> {
        candle_core::bail!("ShapeRecorder: `{name}` was requested without a shape")
    }

    fn contains_tensor(&self, _name: &str) -> bool {
        true
    }
}

/// Builds a model on recorded stand-in weights; returns it with the requested names and shapes.
pub fn record_shapes<M>(
    device: &Device,
    fill: Fill,
    build: impl FnOnce(VarBuilder) -> candle_core::Result<M>,
) -> candle_core::Result<(M, Vec<RequestedTensor>)> {
    let rec = ShapeRecorder::new(fill);
    let m = build(rec.var_builder(device))?;
    Ok((m, rec.requested()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_in_order_and_is_deterministic() {
        let build = |vb: VarBuilder| -> candle_core::Result<Vec<f32>> {
            let w = vb.pp("conv").get((4, 2, 3, 3), "weight")?;
            let v = vb.pp("conv").pp("norm").get(4, "running_var")?;
            let _again = vb.pp("conv").get((4, 2, 3, 3), "weight")?;
            let mut out = w.flatten_all()?.to_vec1::<f32>()?;
            out.extend(v.to_vec1::<f32>()?);
            Ok(out)
        };
        let (a, req) = record_shapes(&Device::Cpu, Fill::Random { seed: 1 }, build).unwrap();
        let (b, _) = record_shapes(&Device::Cpu, Fill::Random { seed: 1 }, build).unwrap();
        let (c, _) = record_shapes(&Device::Cpu, Fill::Random { seed: 2 }, build).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        let bound = 1.0 / 18f32.sqrt();
        assert!(a[..72].iter().all(|x| x.abs() <= bound) && a[..72].iter().any(|x| *x != 0.0));
        assert!(a[72..].iter().all(|x| (0.5..=1.5).contains(x)));
        assert_eq!(
            req,
            vec![
                RequestedTensor { name: "conv.weight".into(), shape: vec![4, 2, 3, 3] },
                RequestedTensor { name: "conv.norm.running_var".into(), shape: vec![4] },
            ]
        );
        let (z, _) = record_shapes(&Device::Cpu, Fill::Zeros, build).unwrap();
        assert!(z.iter().all(|x| *x == 0.0));
    }
}
