//! Data-dependent initialisation of the FrozenBN statistics for training from scratch.
//!
//! With neither ImageNet nor UOAIS weights every FrozenBN is an identity (mean 0, var 1), so a
//! randomly initialised ResNet-50 amplifies the 0–255 input through 17 un-normalised stages:
//! activations reach 1e2–1e3, detection scores ~1e-18 and occlusion logits ~±2000 (golden
//! README; our first from-scratch iterations had loss_occ_cls ≈ 1.4e4 and then diverged).
//! Frozen statistics cannot adapt during training, so they are set once, before the first
//! step, to what batch normalisation would compute on a few training images: each conv's
//! output mean / variance per channel, layer after layer with the earlier layers already
//! normalised. The affine terms keep their init (weight 1, bias 0). Convs and the heads
//! keep their official random init; their inputs are now O(1).

use super::loader::SampleSource;
use super::mapper::Mapper;
use super::model_train::normalised_batch;
use super::params::ParamStore;
use super::rng::seeded;
use crate::config::UoaisConfig;
use crate::modeling::backbone::bodies;
use crate::modeling::backbone::bottleneck::{NormMode, NormObserver};
use crate::modeling::backbone::resnet::ResNet;
use crate::ops::frozen_bn::FrozenBatchNorm;
use anyhow::{ensure, Context, Result};
use candle_core::{DType, Tensor, D};
use candle_nn::VarBuilder;
use std::collections::HashMap;

/// What the calibration measured for one FrozenBN layer.
#[derive(Debug, Clone)]
pub struct CalibratedLayer {
    /// The norm module, e.g. `backbone.bottom_up_depth.res_3.0.conv2.norm`.
    pub norm: String,
    /// Mean over channels of the conv output's per-channel standard deviation before calibration.
    pub mean_std: f32,
}

/// Sets `running_mean` / `running_var` of every FrozenBN in the ResNet bodies of the backbone
/// from the normalised input batch `x` (N, C, H, W as the model sees it). Returns the layers
/// in forward order.
///
/// Each body is the model's own ResNet, loaded from the store's current values with its
/// FrozenBNs left unfolded ([`NormMode::Observed`]); its forward hands every conv's raw output
/// to the calibration, which measures it, stores the statistics and returns the normalised
/// output the next layer sees.
pub fn calibrate_frozen_bn(store: &ParamStore, cfg: &UoaisConfig, x: &Tensor) -> Result<Vec<CalibratedLayer>> {
    let x = x.detach();
    let need: usize = bodies(cfg.backbone.kind).iter().map(|b| b.channels.len()).sum();
    ensure!(x.dim(1)? == need, "calibration needs a {need}-channel input, got {}", x.dim(1)?);
    // Plain values, not the trainable variables: the calibration computes no gradients.
    let values: HashMap<String, Tensor> = store.state_dict().into_iter().collect();
    let vb = VarBuilder::from_tensors(values, DType::F32, store.device()).pp("backbone");
    let mut calibration = Calibration { store, layers: Vec::new() };
    for body in bodies(cfg.backbone.kind) {
        let module = format!("backbone.{}", body.module);
        let net = ResNet::load_with_norms(&cfg.backbone.resnet, body.channels.len(), vb.pp(body.module), body.names, cfg.conv, NormMode::Observed)
            .with_context(|| format!("loading {module} for calibration"))?;
        let input = x.narrow(1, body.channels.start, body.channels.len())?;
        net.forward_observed(&input, &mut calibration).with_context(|| format!("calibrating {module}"))?;
    }
    Ok(calibration.layers)
}

struct Calibration<'a> {
    store: &'a ParamStore,
    layers: Vec<CalibratedLayer>,
}

impl NormObserver for Calibration<'_> {
    /// The FrozenBN of `conv` set to the statistics of its raw output `y`; `y` normalised.
    fn normalise(&mut self, conv: &str, y: Tensor) -> candle_core::Result<Tensor> {
        let err = |e: anyhow::Error| candle_core::Error::Msg(format!("{e:#}"));
        let flat = y.transpose(0, 1)?.flatten_from(1)?.to_dtype(DType::F64)?;
        let mean = flat.mean(D::Minus1)?;
        let var = flat.broadcast_sub(&mean.unsqueeze(1)?)?.sqr()?.mean(D::Minus1)?;
        let mean_std = var.sqrt()?.mean_all()?.to_scalar::<f64>()? as f32;
        if !mean_std.is_finite() {
            return Err(err(anyhow::anyhow!("{conv}: non-finite activations while calibrating")));
        }
        let (mean, var) = (mean.to_dtype(DType::F32)?, var.to_dtype(DType::F32)?);
        let norm = format!("{conv}.norm");
        self.store.set_fixed(&format!("{norm}.running_mean"), mean.clone())?;
        self.store.set_fixed(&format!("{norm}.running_var"), var.clone())?;
        let get = |n: &str| self.store.value(&format!("{norm}.{n}"));
        let bn = FrozenBatchNorm::from_buffers(&get("weight")?, &get("bias")?, &mean, &var)?;
        self.layers.push(CalibratedLayer { norm, mean_std });
        bn.forward(&y)
    }
}

/// Calibrates on `images` training images spread evenly over `source`, mapped without
/// augmentation (the statistics should describe the data, not one random crop).
pub fn calibrate_on_source(
    store: &ParamStore,
    cfg: &UoaisConfig,
    source: &dyn SampleSource,
    images: usize,
) -> Result<Vec<CalibratedLayer>> {
    ensure!(images > 0 && !source.is_empty(), "calibration needs at least one training image");
    let mapper = Mapper::new(&cfg.input, false)?;
    let mut rng = seeded(0, 0);
    let n = images.min(source.len());
    let batch = (0..n)
        .map(|i| {
            let index = i * source.len() / n;
            let sample = source.load(index).with_context(|| format!("calibration image {index}"))?;
            mapper.map(&sample, &mut rng)
        })
        .collect::<Result<Vec<_>>>()?;
    calibrate_frozen_bn(store, cfg, &normalised_batch(&cfg.input, &batch, store.device())?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{presets, BackboneKind};
    use crate::ops::conv::{Conv2d, ConvPolicy, ConvSpec};
    use candle_core::Module;
    use crate::modeling::backbone::Backbone;
    use crate::train::params::var_builder;
    use crate::train::rng::seeded;
    use crate::util::trace::Trace;
    use candle_core::Device;
    use std::sync::Arc;

    /// Per-stage output standard deviations of every ResNet body.
    fn stage_stds(store: &Arc<ParamStore>, cfg: &UoaisConfig, x: &Tensor) -> Vec<f32> {
        let backbone = Backbone::load(cfg, var_builder(store.clone()).pp("backbone")).unwrap();
        let inputs = match cfg.backbone.kind {
            BackboneKind::RgbdLateFusion => vec![x.narrow(1, 0, 3).unwrap(), x.narrow(1, 3, 3).unwrap()],
            _ => vec![x.clone()],
        };
        let mut stds = Vec::new();
        for (net, input) in backbone.resnets().into_iter().zip(inputs) {
            for y in net.forward(&input, &mut Trace::off()).unwrap() {
                let v = y.flatten_all().unwrap().to_dtype(DType::F64).unwrap();
                let m = v.mean_all().unwrap();
                let var = v.broadcast_sub(&m).unwrap().sqr().unwrap().mean_all().unwrap().to_scalar::<f64>().unwrap();
                stds.push(var.sqrt() as f32);
            }
        }
        stds
    }

    #[test]
    fn calibration_normalises_every_frozen_bn_of_a_random_resnet() {
        for cfg in [presets::tiny_rgbd(), presets::tiny_depth()] {
            let dev = Device::Cpu;
            let store = Arc::new(ParamStore::new(HashMap::new(), &cfg, Some(seeded(3, 1)), &dev));
            let c = if cfg.backbone.kind == BackboneKind::RgbdLateFusion { 6 } else { 3 };
            // Mean-subtracted 0..255 pixels, as the model sees them with PIXEL_STD 1.
            let x = (Tensor::rand(0f32, 255., (2, c, 96, 128), &dev).unwrap() - 127.5).unwrap();
            let before = stage_stds(&store, &cfg, &x);
            let layers = calibrate_frozen_bn(&store, &cfg, &x).unwrap();
            let after = stage_stds(&store, &cfg, &x);
            let bodies = before.len() / 4;
            // stem + 16 blocks × 3 convs + 4 shortcuts per body.
            assert_eq!(layers.len(), bodies * 53);
            println!("stage stds before {before:?}\nafter {after:?}");
            assert!(before[3] > 1e3, "an identity-BN random ResNet should blow up, res5 std {}", before[3]);
            for s in &after {
                assert!((0.2..10.0).contains(s), "calibrated stage std {s} is not O(1)");
            }
            // The first layer's statistics are exactly its conv output's.
            let stem = &layers[0].norm;
            let w = store.value(&stem.replace(".norm", ".weight")).unwrap();
            let y = Conv2d::new(w, None, ConvSpec::new(2, 3), ConvPolicy::default()).forward(&x.narrow(1, 0, 3).unwrap()).unwrap();
            let want = y.mean_keepdim(0).unwrap().mean_keepdim(2).unwrap().mean_keepdim(3).unwrap().flatten_all().unwrap();
            let got = store.value(&format!("{stem}.running_mean")).unwrap();
            let diff = (want - got).unwrap().abs().unwrap().max(0).unwrap().to_scalar::<f32>().unwrap();
            assert!(diff < 1e-3, "stem running_mean differs by {diff}");
        }
    }
}
