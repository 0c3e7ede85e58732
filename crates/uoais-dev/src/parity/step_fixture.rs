//! A golden training-step fixture (the layout of `tests/fixtures/train_rgbd`: one deterministic
//! official SGD step): `train_step.safetensors` (inputs, GT, intermediate tensors, parameters and
//! momentum after the step), `grads.safetensors`, `losses.json`, `grad_norms.json`,
//! `config.yaml`. Read with the `safetensors` crate because candle has no i8 dtype.

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};
use safetensors::{Dtype, SafeTensors};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use uoais::config::{yaml, UoaisConfig};

pub struct Raw {
    pub dtype: Dtype,
    pub shape: Vec<usize>,
    pub bytes: Vec<u8>,
}

pub struct StepFixture {
    pub dir: PathBuf,
    pub tensors: HashMap<String, Raw>,
    pub grads: HashMap<String, Raw>,
}

fn read_all(path: &Path) -> Result<HashMap<String, Raw>> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let st = SafeTensors::deserialize(&bytes).with_context(|| format!("{} is not safetensors", path.display()))?;
    Ok(st
        .tensors()
        .into_iter()
        .map(|(n, v)| (n, Raw { dtype: v.dtype(), shape: v.shape().to_vec(), bytes: v.data().to_vec() }))
        .collect())
}

impl StepFixture {
    /// Opens a step fixture folder (the layout of `tests/fixtures/train_rgbd`).
    pub fn open(dir: &Path) -> Result<Self> {
        let dir = dir.to_path_buf();
        Ok(StepFixture {
            tensors: read_all(&dir.join("train_step.safetensors"))?,
            grads: read_all(&dir.join("grads.safetensors"))?,
            dir,
        })
    }

    /// The step's configuration (`config.yaml`, the reference's complete `cfg.dump()`).
    pub fn config(&self) -> Result<UoaisConfig> {
        yaml::load_yaml(&self.dir.join("config.yaml"))
    }

    pub fn raw(&self, name: &str) -> Result<&Raw> {
        self.tensors.get(name).with_context(|| format!("train_step.safetensors has no `{name}`"))
    }

    pub fn shape(&self, name: &str) -> Result<Vec<usize>> {
        Ok(self.raw(name)?.shape.clone())
    }

    pub fn f32(&self, name: &str) -> Result<Vec<f32>> {
        let r = self.raw(name)?;
        if r.dtype != Dtype::F32 {
            bail!("{name}: {:?}, expected F32", r.dtype);
        }
        Ok(r.bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }

    pub fn i64(&self, name: &str) -> Result<Vec<i64>> {
        let r = self.raw(name)?;
        if r.dtype != Dtype::I64 {
            bail!("{name}: {:?}, expected I64", r.dtype);
        }
        Ok(r.bytes.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap())).collect())
    }

    pub fn i8(&self, name: &str) -> Result<Vec<i8>> {
        let r = self.raw(name)?;
        if r.dtype != Dtype::I8 {
            bail!("{name}: {:?}, expected I8", r.dtype);
        }
        Ok(r.bytes.iter().map(|&b| b as i8).collect())
    }

    pub fn u8(&self, name: &str) -> Result<Vec<u8>> {
        let r = self.raw(name)?;
        if r.dtype != Dtype::U8 {
            bail!("{name}: {:?}, expected U8", r.dtype);
        }
        Ok(r.bytes.clone())
    }

    pub fn boxes(&self, name: &str) -> Result<Vec<[f32; 4]>> {
        Ok(self.f32(name)?.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect())
    }

    /// An F32 tensor as a candle tensor of its shape.
    pub fn tensor(&self, name: &str) -> Result<Tensor> {
        Ok(Tensor::from_vec(self.f32(name)?, self.shape(name)?, &Device::Cpu)?)
    }

    pub fn grad(&self, name: &str) -> Result<Tensor> {
        let r = self.grads.get(name).with_context(|| format!("grads.safetensors has no `{name}`"))?;
        let v: Vec<f32> = r.bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        Ok(Tensor::from_vec(v, r.shape.clone(), &Device::Cpu)?)
    }

    pub fn grad_names(&self) -> Vec<String> {
        let mut v: Vec<String> = self.grads.keys().cloned().collect();
        v.sort();
        v
    }

    /// losses.json `loss_dict`, in `sum_order`, and the total.
    pub fn losses(&self) -> Result<(Vec<(String, f64)>, f64)> {
        let path = self.dir.join("losses.json");
        let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&path)?)?;
        let order = j["sum_order"].as_array().context("losses.json: no sum_order")?;
        let mut out = Vec::new();
        for n in order {
            let n = n.as_str().context("sum_order entry")?;
            out.push((n.to_string(), j["loss_dict"][n].as_f64().with_context(|| format!("losses.json: no {n}"))?));
        }
        Ok((out, j["total_loss"].as_f64().context("losses.json: no total_loss")?))
    }

    /// grad_norms.json: name → norm (None where the official grad is None).
    pub fn grad_norms(&self) -> Result<Vec<(String, Option<f64>)>> {
        let path = self.dir.join("grad_norms.json");
        let text = std::fs::read_to_string(&path)?;
        // keep the file's order (named_parameters order)
        let map: serde_json::Map<String, serde_json::Value> = serde_json::from_str(&text)?;
        Ok(map.into_iter().map(|(k, v)| (k, v.as_f64())).collect())
    }

    /// Mask stack `[G, H, W]` as one Vec per instance.
    pub fn masks(&self, name: &str) -> Result<(Vec<Vec<u8>>, usize, usize)> {
        let shape = self.shape(name)?;
        let (g, h, w) = (shape[0], shape[1], shape[2]);
        let v = self.u8(name)?;
        Ok(((0..g).map(|i| v[i * h * w..(i + 1) * h * w].to_vec()).collect(), h, w))
    }

    /// The ground truth of the step as the trainer holds it.
    /// The step's one training image (`input.image_chw_uint8`) with its GT.
    pub fn sample(&self) -> Result<uoais::train::mapper::TrainSample> {
        let shape = self.shape("input.image_chw_uint8")?;
        if shape.len() != 3 {
            bail!("input.image_chw_uint8 has shape {shape:?}, expected (C, H, W)");
        }
        Ok(uoais::train::mapper::TrainSample { image: self.u8("input.image_chw_uint8")?, channels: shape[0], height: shape[1], width: shape[2], gt: self.gt()? })
    }

    /// The reference's training-time RPN proposals of the step.
    pub fn proposals(&self) -> Result<uoais::modeling::proposal_generator::Proposals> {
        Ok(uoais::modeling::proposal_generator::Proposals { boxes: self.boxes("rpn.proposals.boxes")?, objectness_logits: self.f32("rpn.proposals.objectness_logits")? })
    }

    pub fn gt(&self) -> Result<uoais::train::gt::GtInstances> {
        let (amodal, h, w) = self.masks("gt.amodal_masks")?;
        let (visible, _, _) = self.masks("gt.visible_masks")?;
        let (occluded, _, _) = self.masks("gt.occluded_masks")?;
        let gt = uoais::train::gt::GtInstances {
            height: h,
            width: w,
            boxes: self.boxes("gt.boxes")?,
            classes: self.i64("gt.classes")?,
            amodal_masks: amodal,
            visible_masks: visible,
            occluded_masks: occluded,
            occluded_rate: self.f32("gt.occluded_rate")?,
        };
        gt.validate()?;
        Ok(gt)
    }
}
