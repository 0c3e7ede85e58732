//! From-scratch initialisation by the official rules, keyed on the checkpoint name
//! (TRAINING.md §4), drawn from the trainer's seeded stream so runs are reproducible.

use super::rng::TrainRng;
use candle_core::{Device, Shape, Tensor};
use rand::Rng;

/// How one tensor starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InitRule {
    Const(f32),
    Normal { std: f32 },
    Uniform { bound: f32 },
}

/// torch's fan-out of a weight: dim 0 × receptive field (conv `[out, in, k, k]`, transposed conv
/// `[in, out, k, k]` — as torch computes it —, linear `[out, in]`).
fn fan_out(dims: &[usize]) -> usize {
    dims.first().copied().unwrap_or(1) * dims.iter().skip(2).product::<usize>()
}

fn fan_in(dims: &[usize]) -> usize {
    dims.get(1).copied().unwrap_or(1) * dims.iter().skip(2).product::<usize>()
}

/// The rule for `name` of shape `dims`.
pub fn rule_for(name: &str, dims: &[usize]) -> InitRule {
    let is_bias = name.ends_with(".bias");
    if name.contains(".norm.") || name.ends_with("running_mean") || name.ends_with("running_var") {
        let one = name.ends_with(".weight") || name.ends_with("running_var");
        return InitRule::Const(if one { 1.0 } else { 0.0 });
    }
    if name.starts_with("backbone.fusion_layers.") {
        // PyTorch default conv init: kaiming_uniform(a = √5) → bound 1/√fan_in, bias the same.
        // The bias's fan-in is the weight's; derived from the conv geometry the name implies
        // is not possible here, so the caller passes the weight's dims for biases (see init_tensor).
        return InitRule::Uniform { bound: 1.0 / (fan_in(dims).max(1) as f32).sqrt() };
    }
    if is_bias {
        return InitRule::Const(0.0);
    }
    if name.starts_with("backbone.fpn_") {
        // Caffe2 Xavier: kaiming_uniform(a = 1) → bound √(3 / fan_in).
        return InitRule::Uniform { bound: (3.0 / fan_in(dims).max(1) as f32).sqrt() };
    }
    if name.starts_with("proposal_generator.") || name.ends_with("box_predictor.cls_score.weight") {
        return InitRule::Normal { std: 0.01 };
    }
    if name.ends_with("box_predictor.bbox_pred.weight")
        || name.ends_with("visible_mask_head.predictor.weight")
        || name.ends_with("amodal_mask_head.predictor.weight")
    {
        return InitRule::Normal { std: 0.001 };
    }
    // MSRA fill: kaiming normal, mode fan_out, ReLU gain (ResNets, box head, F_B, mask heads,
    // the occlusion head including its linear predictor).
    InitRule::Normal { std: (2.0 / fan_out(dims).max(1) as f32).sqrt() }
}

fn standard_normal(rng: &mut TrainRng) -> f32 {
    // Box–Muller on (0, 1] × [0, 1).
    let u1: f64 = 1.0 - rng.gen::<f64>();
    let u2: f64 = rng.gen::<f64>();
    ((-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()) as f32
}

/// A freshly initialised f32 tensor for `name`.
pub fn init_tensor(name: &str, shape: &Shape, rng: &mut TrainRng, device: &Device) -> candle_core::Result<Tensor> {
    let dims = shape.dims();
    let n = shape.elem_count();
    // A fusion-layer bias draws with its weight's fan-in: fusion layers are 1×1 convs from
    // 2C to C channels, so fan_in = 2 × bias length.
    let rule = if name.starts_with("backbone.fusion_layers.") && name.ends_with(".bias") {
        InitRule::Uniform { bound: 1.0 / ((2 * n).max(1) as f32).sqrt() }
    } else {
        rule_for(name, dims)
    };
    let v: Vec<f32> = match rule {
        InitRule::Const(c) => vec![c; n],
        InitRule::Normal { std } => (0..n).map(|_| std * standard_normal(rng)).collect(),
        InitRule::Uniform { bound } => (0..n).map(|_| rng.gen_range(-bound..=bound)).collect(),
    };
    Tensor::from_vec(v, shape.clone(), device)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_follow_the_spec_table() {
        assert_eq!(rule_for("backbone.bottom_up_rgb.res2.0.conv1.norm.weight", &[64]), InitRule::Const(1.0));
        assert_eq!(rule_for("backbone.bottom_up_rgb.res2.0.conv1.norm.running_var", &[64]), InitRule::Const(1.0));
        assert_eq!(rule_for("backbone.bottom_up_rgb.res2.0.conv1.norm.bias", &[64]), InitRule::Const(0.0));
        assert_eq!(rule_for("proposal_generator.rpn_head.conv.weight", &[256, 256, 3, 3]), InitRule::Normal { std: 0.01 });
        assert_eq!(rule_for("roi_heads.box_head.conv1.bias", &[256]), InitRule::Const(0.0));
        // occlusion predictor: MSRA fan_out on [2, 12544] → std 1
        assert_eq!(rule_for("roi_heads.occ_cls_mask_head.predictor.weight", &[2, 12544]), InitRule::Normal { std: 1.0 });
        assert_eq!(
            rule_for("backbone.fpn_lateral2.weight", &[256, 256, 1, 1]),
            InitRule::Uniform { bound: (3.0f32 / 256.0).sqrt() }
        );
        let InitRule::Normal { std } = rule_for("roi_heads.extraction_mlc_layer0.weight", &[256, 256, 2, 2]) else {
            panic!()
        };
        assert!((std - (2.0f32 / 1024.0).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn init_is_reproducible_and_has_the_right_spread() -> candle_core::Result<()> {
        let s: Shape = (64, 32, 3, 3).into();
        let a = init_tensor("roi_heads.box_head.conv1.weight", &s, &mut crate::train::rng::seeded(1, 0), &Device::Cpu)?;
        let b = init_tensor("roi_heads.box_head.conv1.weight", &s, &mut crate::train::rng::seeded(1, 0), &Device::Cpu)?;
        let (va, vb) = (a.flatten_all()?.to_vec1::<f32>()?, b.flatten_all()?.to_vec1::<f32>()?);
        assert_eq!(va, vb);
        let var: f32 = va.iter().map(|x| x * x).sum::<f32>() / va.len() as f32;
        let expect = 2.0 / (64.0 * 9.0);
        assert!((var / expect - 1.0).abs() < 0.1, "variance {var} vs {expect}");
        Ok(())
    }
}
