//! Shared helpers of the training tests: the `train_rgbd` golden step (train_step.safetensors,
//! grads.safetensors, losses.json, grad_norms.json), read with the `safetensors` crate because
//! candle has no i8 dtype.
#![allow(dead_code)]

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};
use safetensors::{Dtype, SafeTensors};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use uoais_dev::fixture::test_fixture_dir;

pub const LEVELS: [&str; 5] = ["p2", "p3", "p4", "p5", "p6"];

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
    pub fn open() -> Result<Self> {
        let dir = test_fixture_dir("train_rgbd");
        Ok(StepFixture {
            tensors: read_all(&dir.join("train_step.safetensors"))?,
            grads: read_all(&dir.join("grads.safetensors"))?,
            dir,
        })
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

/// The train_rgbd config: tiny_rgbd plus the fixture's overrides (README "Config overrides").
pub fn train_rgbd_config() -> uoais::config::UoaisConfig {
    let mut c = uoais::config::presets::tiny_rgbd();
    c.rpn.batch_size_per_image = 200_000;
    c.roi_heads.batch_size_per_image = 8192;
    c.input.color_augmentation = false;
    c.input.perlin_distortion = false;
    c
}

/// Every target of the step, computed by our code from the fixture's GT and proposals.
pub struct StepTargets {
    pub gt: uoais::train::gt::GtInstances,
    pub anchors: Vec<[f32; 4]>,
    pub anchor_targets: uoais::train::rpn_targets::AnchorTargets,
    pub rois: uoais::train::roi_targets::SampledRois,
    pub fg: Vec<usize>,
    pub visible_targets: Vec<u8>,
    pub amodal_targets: Vec<u8>,
    pub occluded: Vec<bool>,
}

pub fn step_targets(fx: &StepFixture) -> Result<StepTargets> {
    use uoais::train::sampling::Shuffle;
    let cfg = train_rgbd_config();
    let gt = fx.gt()?;
    let mut sizes = Vec::new();
    for l in LEVELS {
        let s = fx.shape(&format!("rpn.objectness_logits.{l}"))?;
        sizes.push((s[2], s[3]));
    }
    let gen = uoais::modeling::anchor_generator::DefaultAnchorGenerator::new(&cfg.anchors, &[4, 8, 16, 32, 64])?;
    let anchors: Vec<[f32; 4]> = gen.grid_anchors(&sizes).into_iter().flatten().collect();
    let anchor_targets = uoais::train::rpn_targets::AnchorLabeler::new(&cfg.rpn)?.label_and_sample(
        &anchors,
        &gt.boxes,
        &mut Shuffle::Identity,
    );
    let proposals = uoais::modeling::proposal_generator::Proposals {
        boxes: fx.boxes("rpn.proposals.boxes")?,
        objectness_logits: fx.f32("rpn.proposals.objectness_logits")?,
    };
    let labeler = uoais::train::roi_targets::RoiLabeler::new(&cfg.roi_heads)?;
    let cand = labeler.candidates(&proposals, &gt.boxes);
    let (_, rois) = labeler.label_and_sample(&cand, &gt.boxes, &gt.classes, &mut Shuffle::Identity);
    let fg = rois.foreground();
    let crop = |masks: &Vec<Vec<u8>>| -> Vec<u8> {
        fg.iter()
            .flat_map(|&i| {
                uoais::train::mask_targets::crop_and_resize(
                    &masks[rois.matched_gt[i].unwrap()],
                    gt.height,
                    gt.width,
                    rois.boxes[i],
                    28,
                )
            })
            .collect()
    };
    let visible_targets = crop(&gt.visible_masks);
    let amodal_targets = crop(&gt.amodal_masks);
    let occ = gt.occluded();
    let occluded = fg.iter().map(|&i| occ[rois.matched_gt[i].unwrap()]).collect();
    Ok(StepTargets { anchors, anchor_targets, fg, visible_targets, amodal_targets, occluded, rois, gt })
}

/// |a − b| / |b|.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-30)
}
