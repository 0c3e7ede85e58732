//! Initial weights for `uoais train --weights`: a whole UOAIS-Net checkpoint (detectron2 names),
//! or an ImageNet ResNet-50 for the RGB branch (RGB-D) / the single ResNet (depth-only) in
//! torchvision naming (`conv1`, `bn1`, `layerK.i.*`), detectron2 naming (`stem.conv1`,
//! `resK.i.*`) or Caffe2 naming (the official initialisation, model-zoo
//! `ImageNetPretrained/MSRA/R-50.pkl`: `conv1_w`, `res_conv1_bn_s`, `res2_0_branch2a_w`, …).
//! The depth branch of the RGB-D model is never initialised from it (TRAINING.md §7).
//!
//! Caffe2 files hold only the BN affine terms (`*_bn_s`, `*_bn_b`); the FrozenBN statistics
//! they lack are then initialised as detectron2's FrozenBN legacy-state loader sets them,
//! running_mean 0 and running_var 1.0 (not 1 − eps: the frozen BN computes
//! weight / sqrt(1 + 1e-5), as the official model does).

use crate::config::{BackboneKind, UoaisConfig};
use anyhow::{bail, Result};
use candle_core::Tensor;
use std::collections::HashMap;

/// detectron2 name of a torchvision ResNet tensor (`None`: not part of the trunk, e.g. `fc.*`).
fn torchvision_to_detectron2(name: &str) -> Option<String> {
    let bn = |s: &str| s.replace("bn1", "conv1.norm").replace("bn2", "conv2.norm").replace("bn3", "conv3.norm");
    if let Some(rest) = name.strip_prefix("conv1.") {
        return Some(format!("stem.conv1.{rest}"));
    }
    if let Some(rest) = name.strip_prefix("bn1.") {
        return Some(format!("stem.conv1.norm.{rest}"));
    }
    let rest = name.strip_prefix("layer")?;
    let (k, rest) = rest.split_once('.')?;
    let stage: usize = k.parse().ok()?;
    let rest = rest.replace("downsample.0.", "shortcut.").replace("downsample.1.", "shortcut.norm.");
    Some(format!("res{}.{}", stage + 1, bn(&rest)))
}

/// detectron2 name of a Caffe2 ResNet blob, as `convert_basic_c2_names` renames it
/// (`None`: not a trunk tensor, e.g. the `fc1000` classifier, or optimizer `*_momentum`).
fn caffe2_to_detectron2(name: &str) -> Option<String> {
    if name.ends_with("_momentum") {
        return None;
    }
    let mut k = name.replace('_', ".");
    let replace_end = |k: &mut String, from: &str, to: &str| {
        if let Some(stem) = k.strip_suffix(from) {
            *k = format!("{stem}{to}");
        }
    };
    replace_end(&mut k, ".b", ".bias");
    replace_end(&mut k, ".w", ".weight");
    for (from, to) in [
        ("bn.s", "norm.weight"),
        ("bn.bias", "norm.bias"),
        ("bn.rm", "norm.running_mean"),
        ("bn.riv", "norm.running_var"),
        ("bn.running.mean", "norm.running_mean"),
        ("bn.running.var", "norm.running_var"),
        ("bn.gamma", "norm.weight"),
        ("bn.beta", "norm.bias"),
        ("gn.s", "norm.weight"),
        ("gn.bias", "norm.bias"),
    ] {
        replace_end(&mut k, from, to);
    }
    if let Some(rest) = k.strip_prefix("res.conv1.norm.") {
        k = format!("conv1.norm.{rest}");
    }
    if let Some(rest) = k.strip_prefix("conv1.") {
        k = format!("stem.conv1.{rest}");
    }
    for (from, to) in [(".branch1.", ".shortcut."), (".branch2a.", ".conv1."), (".branch2b.", ".conv2."), (".branch2c.", ".conv3.")] {
        k = k.replace(from, to);
    }
    let trunk = k.starts_with("stem.") || (k.starts_with("res") && k[3..].starts_with(|c: char| c.is_ascii_digit()));
    trunk.then_some(k)
}

/// Whether the names are Caffe2 blob names (`res2_0_branch2a_w`, `res_conv1_bn_s`, `conv1_w`).
fn is_caffe2(loaded: &HashMap<String, Tensor>) -> bool {
    loaded.keys().any(|k| k == "conv1_w" || k.starts_with("res_conv1_") || (k.starts_with("res") && k.contains("_branch")))
}

/// The model-level state dict to start from.
pub fn initial_weights(loaded: HashMap<String, Tensor>, cfg: &UoaisConfig) -> Result<HashMap<String, Tensor>> {
    if loaded.keys().any(|k| k.starts_with("backbone.") || k.starts_with("roi_heads.")) {
        return Ok(loaded);
    }
    let prefix = match cfg.backbone.kind {
        BackboneKind::RgbdLateFusion => "backbone.bottom_up_rgb.",
        BackboneKind::Depth | BackboneKind::Rgb => "backbone.bottom_up.",
    };
    let caffe2 = is_caffe2(&loaded);
    let mut out = HashMap::new();
    for (k, v) in loaded {
        if k.ends_with("num_batches_tracked") {
            continue;
        }
        let name = if caffe2 {
            caffe2_to_detectron2(&k)
        } else if k.starts_with("stem.") || k.starts_with("res") {
            Some(k.clone())
        } else {
            torchvision_to_detectron2(&k)
        };
        if let Some(n) = name {
            out.insert(format!("{prefix}{n}"), v);
        }
    }
    if out.is_empty() {
        bail!("the weights file has neither UOAIS-Net names nor ResNet trunk names (torchvision, detectron2 or Caffe2)");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torchvision_names() {
        assert_eq!(torchvision_to_detectron2("conv1.weight").unwrap(), "stem.conv1.weight");
        assert_eq!(torchvision_to_detectron2("bn1.running_var").unwrap(), "stem.conv1.norm.running_var");
        assert_eq!(torchvision_to_detectron2("layer1.0.conv2.weight").unwrap(), "res2.0.conv2.weight");
        assert_eq!(torchvision_to_detectron2("layer3.5.bn3.bias").unwrap(), "res4.5.conv3.norm.bias");
        assert_eq!(torchvision_to_detectron2("layer2.0.downsample.1.weight").unwrap(), "res3.0.shortcut.norm.weight");
        assert!(torchvision_to_detectron2("fc.weight").is_none());
    }

    #[test]
    fn caffe2_names() {
        let c = |n: &str| caffe2_to_detectron2(n);
        assert_eq!(c("conv1_w").unwrap(), "stem.conv1.weight");
        assert_eq!(c("res_conv1_bn_s").unwrap(), "stem.conv1.norm.weight");
        assert_eq!(c("res_conv1_bn_b").unwrap(), "stem.conv1.norm.bias");
        assert_eq!(c("res2_0_branch2a_w").unwrap(), "res2.0.conv1.weight");
        assert_eq!(c("res2_0_branch2b_bn_s").unwrap(), "res2.0.conv2.norm.weight");
        assert_eq!(c("res3_3_branch2c_bn_b").unwrap(), "res3.3.conv3.norm.bias");
        assert_eq!(c("res4_0_branch1_w").unwrap(), "res4.0.shortcut.weight");
        assert_eq!(c("res4_0_branch1_bn_rm").unwrap(), "res4.0.shortcut.norm.running_mean");
        assert_eq!(c("res5_2_branch2a_bn_riv").unwrap(), "res5.2.conv1.norm.running_var");
        assert!(c("fc1000_w").is_none());
        assert!(c("pred_b").is_none());
        assert!(c("res2_0_branch2a_w_momentum").is_none());
    }
}
