//! Gradients checked against central finite differences, independently of any reference
//! implementation: each module of the model runs in f64 (weights, activations, ROIAlign, the
//! convolutions through candle's f64 autograd) on inputs taken from a golden fixture, and the
//! autograd gradient of `f(θ) = Σₖ Σ Rₖ ⊙ outₖ(θ)` (fixed random `Rₖ`) is compared with
//! `(f(θ + h) − f(θ − h)) / 2h` for sampled elements of every parameter tensor of the module:
//! the element with the largest gradient and one chosen pseudo-randomly.
//!
//! Modules: the RGB and depth stems with res2, the fusion layers, the FPN, the RPN head, the box
//! head with its predictor, ROIAlign with several consumers (FPN convs feeding the box and the
//! mask pooler), and the three mask heads (guidance, trunk, MLC fusion, deconv, predictor) with
//! the F_B extractor.
//!
//! In f64 the convolutions differentiate through candle's own conv; the f32 training op's
//! backward (`ops/conv/tracked.rs`) is checked separately against a direct f64 convolution
//! (`tests/train_conv_grad.rs`). Everything else — concatenations, ROIAlign, the 2×2 deconv,
//! FrozenBN folds, the heads' wiring — is the model's own code here.

use crate::fixture::Fixture;
use anyhow::{ensure, Context, Result};
use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use std::path::Path;
use uoais::config::{yaml, UoaisConfig};
use uoais::modeling::backbone::resnet::{ResNet, ResNetNames};
use uoais::modeling::backbone::rgbd_fusion::FusionLayers;
use uoais::modeling::fpn::Fpn;
use uoais::modeling::poolers::RoiPooler;
use uoais::modeling::proposal_generator::rpn_head::StandardRpnHead;
use uoais::modeling::roi_heads::fast_rcnn::BoxBranch;
use uoais::modeling::roi_heads::hom::HomHead;
use uoais::util::trace::Trace;

/// Central-difference step (absolute; the weights are O(1e-2..1)). Small, because each module
/// is piecewise linear in any one parameter (ReLU, max-pool): a step across a kink is the only
/// error of a central difference, and the number of kinks crossed grows with the step. The
/// rounding that a small step amplifies is kept small by differencing the outputs element by
/// element before summing (see `check`).
const STEP: f64 = 1e-7;
/// Side of the square input crop the stems run on (square: candle's conv backward mixes up the
/// two axes' output padding on odd non-square inputs).
const STEM_CROP: usize = 64;
/// Proposals the box head is checked on.
const BOX_ROWS: usize = 32;

/// One checked element.
#[derive(Debug, Clone)]
pub struct Sample {
    pub tensor: String,
    pub index: usize,
    pub autograd: f64,
    pub finite_difference: f64,
    /// The central-difference step the finite difference was taken with.
    pub step: f64,
}

impl Sample {
    /// |autograd − FD| / max(|autograd|, |FD|, 1e-8 · scale): a gradient that is zero both ways
    /// agrees.
    pub fn rel_error(&self, scale: f64) -> f64 {
        let d = (self.autograd - self.finite_difference).abs();
        d / self.autograd.abs().max(self.finite_difference.abs()).max(1e-8 * scale).max(1e-300)
    }
}

/// The samples of one module and its worst relative error.
#[derive(Debug, Clone)]
pub struct ModuleResult {
    pub module: &'static str,
    pub tensors: usize,
    pub samples: Vec<Sample>,
    /// The largest |autograd| of the module (the floor of the relative measure).
    pub scale: f64,
}

impl ModuleResult {
    pub fn worst(&self) -> Option<&Sample> {
        self.samples.iter().max_by(|a, b| a.rel_error(self.scale).total_cmp(&b.rel_error(self.scale)))
    }

    pub fn worst_error(&self) -> f64 {
        self.worst().map_or(0.0, |s| s.rel_error(self.scale))
    }
}

/// The whole table.
pub fn table(results: &[ModuleResult]) -> String {
    let mut s = format!("{:<34} {:>7} {:>8} {:>11}  worst element\n", "module", "tensors", "samples", "worst rel");
    for r in results {
        let w = r.worst().map(|w| format!("{}[{}] autograd {:.6e} FD {:.6e} (h {:.0e})", w.tensor, w.index, w.autograd, w.finite_difference, w.step)).unwrap_or_default();
        s.push_str(&format!("{:<34} {:>7} {:>8} {:>11.2e}  {w}\n", r.module, r.tensors, r.samples.len(), r.worst_error()));
    }
    s
}

/// What a module computes from the f64 weights: its outputs.
type Eval<'a> = Box<dyn Fn(&VarBuilder) -> Result<Vec<Tensor>> + 'a>;

struct Case<'a> {
    module: &'static str,
    /// Parameter tensors checked: every state-dict name starting with one of these.
    prefixes: Vec<&'static str>,
    eval: Eval<'a>,
}

/// Runs the check on a model fixture folder (`config.yaml`, `model_final.pth`,
/// `activations.safetensors` with the stage tensors of `tests/fixtures/tiny_rgbd`).
pub fn run(dir: &Path) -> Result<Vec<ModuleResult>> {
    let fx = Fixture::open(dir)?;
    let cfg = yaml::load_yaml(&dir.join("config.yaml"))?;
    ensure!(cfg.backbone.kind == uoais::config::BackboneKind::RgbdLateFusion, "the gradient check covers the RGB-D model");
    let state = uoais::checkpoint::load_state_dict(&dir.join("model_final.pth"))?;
    let varmap = f64_varmap(&state)?;
    let names: Vec<String> = state.keys().cloned().collect();
    let mut results = Vec::new();
    for case in cases(&fx, &cfg)? {
        results.push(check(&case, &varmap, &names).with_context(|| format!("gradient check of {}", case.module))?);
    }
    Ok(results)
}

/// Every float tensor of a state dict as an f64 variable.
pub fn f64_varmap<'a>(weights: impl IntoIterator<Item = (&'a String, &'a Tensor)>) -> Result<VarMap> {
    let varmap = VarMap::new();
    {
        let mut data = varmap.data().lock().expect("var map");
        for (name, t) in weights {
            if t.dtype().is_float() {
                data.insert(name.clone(), Var::from_tensor(&t.to_dtype(DType::F64)?)?);
            }
        }
    }
    Ok(varmap)
}

fn f64_of(fx: &Fixture, name: &str) -> Result<Tensor> {
    Ok(fx.get(name)?.to_dtype(DType::F64)?)
}

fn levels(fx: &Fixture, prefix: &str, range: std::ops::RangeInclusive<usize>) -> Result<Vec<Tensor>> {
    range.map(|k| f64_of(fx, &format!("{prefix}{k}"))).collect()
}

fn boxes(fx: &Fixture, name: &str, rows: usize) -> Result<Vec<[f32; 4]>> {
    let t = fx.get(name)?;
    let n = t.dim(0)?.min(rows);
    Ok(t.narrow(0, 0, n)?.to_vec2::<f32>()?.into_iter().map(|r| [r[0], r[1], r[2], r[3]]).collect())
}

/// The normalised network input of the fixture, cropped to a square at the top left.
fn network_input(fx: &Fixture, cfg: &UoaisConfig) -> Result<Tensor> {
    let rgb = fx.get("input.rgb_bgr_uint8")?.to_dtype(DType::F64)?.permute((2, 0, 1))?;
    let depth = fx.get("input.depth_normalized_uint8")?.to_dtype(DType::F64)?.permute((2, 0, 1))?;
    let x = Tensor::cat(&[rgb, depth], 0)?.narrow(1, 0, STEM_CROP)?.narrow(2, 0, STEM_CROP)?;
    let c = cfg.input.pixel_mean.len();
    ensure!(x.dim(0)? == c, "input has {} channels, PIXEL_MEAN {c}", x.dim(0)?);
    let mean = Tensor::from_vec(cfg.input.pixel_mean.iter().map(|&v| v as f64).collect::<Vec<_>>(), (c, 1, 1), &Device::Cpu)?;
    let std = Tensor::from_vec(cfg.input.pixel_std.iter().map(|&v| v as f64).collect::<Vec<_>>(), (c, 1, 1), &Device::Cpu)?;
    Ok(x.broadcast_sub(&mean)?.broadcast_div(&std)?.unsqueeze(0)?)
}

fn cases<'a>(fx: &'a Fixture, cfg: &'a UoaisConfig) -> Result<Vec<Case<'a>>> {
    let x = network_input(fx, cfg)?;
    let rc = &cfg.backbone.resnet;
    let policy = cfg.conv;
    let stem = |branch: &'static str, names: ResNetNames, channels: std::ops::Range<usize>| -> Eval<'a> {
        let x = x.narrow(1, channels.start, channels.len()).expect("input channels");
        Box::new(move |vb: &VarBuilder| {
            let net = ResNet::load(rc, 3, vb.pp("backbone").pp(branch), names.clone(), policy)?;
            Ok(vec![net.stage(2, &net.stem(&x)?)?])
        })
    };
    let rgb_feats = levels(fx, "backbone.rgb.res", 2..=5)?;
    let depth_feats = levels(fx, "backbone.depth.res_", 2..=5)?;
    let fused = levels(fx, "backbone.fused.res", 2..=5)?;
    let in_channels: Vec<usize> = fused.iter().map(|t| t.dim(1)).collect::<candle_core::Result<_>>()?;
    let p_levels = levels(fx, "fpn.p", 2..=6)?;
    let proposals = boxes(fx, "rpn.proposals.boxes", BOX_ROWS)?;
    let det_boxes = boxes(fx, "det.boxes", usize::MAX)?;
    let mask_pooled = f64_of(fx, "mask.pooled")?;
    let g1 = f64_of(fx, "det.box_head_conv1")?;
    let rpn_anchors = cfg.anchors.aspect_ratios.first().map_or(1, |a| a.len()) * cfg.anchors.sizes.first().map_or(1, |s| s.len());
    let mask_pooler = RoiPooler::for_mask_head(&cfg.mask_head)?;
    let hom_outputs = |hom: &HomHead, pooled: &Tensor, g1: &Tensor| -> Result<Vec<Tensor>> {
        let f_b = hom.box_features(g1, &mut Trace::off())?;
        let out = hom.forward(pooled, f_b.as_ref(), &mut Trace::off())?;
        let mut v = vec![out.visible_logits, out.amodal_logits];
        v.extend(out.occlusion_logits);
        Ok(v)
    };
    Ok(vec![
        Case { module: "RGB stem + res2", prefixes: vec!["backbone.bottom_up_rgb.stem.", "backbone.bottom_up_rgb.res2.0."], eval: stem("bottom_up_rgb", ResNetNames::detectron2("rgb"), 0..3) },
        Case { module: "depth stem + res_2", prefixes: vec!["backbone.bottom_up_depth.stem.", "backbone.bottom_up_depth.res_2.0."], eval: stem("bottom_up_depth", ResNetNames::depth_branch("depth"), 3..6) },
        Case {
            module: "fusion layers",
            prefixes: vec!["backbone.fusion_layers."],
            eval: Box::new(move |vb: &VarBuilder| {
                let channels: Vec<usize> = rgb_feats.iter().map(|t| t.dim(1)).collect::<candle_core::Result<_>>()?;
                Ok(FusionLayers::load(vb.pp("backbone").pp("fusion_layers"), &channels, policy)?.forward(&rgb_feats, &depth_feats, &mut Trace::off())?)
            }),
        },
        Case {
            module: "FPN",
            prefixes: vec!["backbone.fpn_"],
            eval: {
                let (fused, in_channels) = (fused.clone(), in_channels.clone());
                Box::new(move |vb: &VarBuilder| Ok(Fpn::load(cfg, vb.pp("backbone"), &in_channels)?.forward(&fused, &mut Trace::off())?.levels))
            },
        },
        Case {
            module: "RPN head",
            prefixes: vec!["proposal_generator.rpn_head."],
            eval: {
                let p_levels = p_levels.clone();
                Box::new(move |vb: &VarBuilder| {
                    let head = StandardRpnHead::load(vb.pp("proposal_generator").pp("rpn_head"), cfg.backbone.fpn_out_channels, rpn_anchors, 4, policy)?;
                    let (mut logits, deltas) = head.forward(&p_levels)?;
                    logits.extend(deltas);
                    Ok(logits)
                })
            },
        },
        Case {
            module: "box head + predictor",
            prefixes: vec!["roi_heads.box_head.", "roi_heads.box_predictor."],
            eval: {
                let (p_levels, proposals) = (p_levels.clone(), proposals.clone());
                Box::new(move |vb: &VarBuilder| {
                    let branch = BoxBranch::load(cfg, vb.pp("roi_heads"))?;
                    let pooled = branch.pooler.forward(&p_levels[..4], &proposals)?;
                    let (out, g1) = branch.head.forward(&pooled)?;
                    let (logits, deltas) = branch.predictor.forward(&out)?;
                    Ok(vec![logits, deltas, g1])
                })
            },
        },
        Case {
            module: "ROIAlign, two consumers (FPN out)",
            prefixes: vec!["backbone.fpn_output2.", "backbone.fpn_output3."],
            eval: {
                let (fused, in_channels, proposals, det_boxes, g1) = (fused.clone(), in_channels.clone(), proposals.clone(), det_boxes.clone(), g1.clone());
                let mask_pooler = mask_pooler.clone();
                Box::new(move |vb: &VarBuilder| {
                    let p = Fpn::load(cfg, vb.pp("backbone"), &in_channels)?.forward(&fused, &mut Trace::off())?.levels;
                    let branch = BoxBranch::load(cfg, vb.pp("roi_heads"))?;
                    let (box_out, _) = branch.head.forward(&branch.pooler.forward(&p[..4], &proposals)?)?;
                    let hom = HomHead::load(cfg, &vb.pp("roi_heads"))?;
                    let mut outs = hom_outputs(&hom, &mask_pooler.forward(&p[..4], &det_boxes)?, &g1)?;
                    outs.push(box_out);
                    Ok(outs)
                })
            },
        },
        Case {
            module: "mask heads + F_B extractor",
            prefixes: vec![
                "roi_heads.visible_mask_head.visible_guidance_layer0.",
                "roi_heads.visible_mask_head.visible_mask_fcn1.",
                "roi_heads.visible_mask_head.visible_mlc_layer0.",
                "roi_heads.visible_mask_head.deconv.",
                "roi_heads.visible_mask_head.predictor.",
                "roi_heads.amodal_mask_head.amodal_guidance_layer0.",
                "roi_heads.amodal_mask_head.amodal_mask_fcn4.",
                "roi_heads.amodal_mask_head.amodal_mlc_layer1.",
                "roi_heads.amodal_mask_head.predictor.",
                "roi_heads.occ_cls_mask_head.occlusion_guidance_layer0.",
                "roi_heads.occ_cls_mask_head._occ_cls_fcn2.",
                "roi_heads.occ_cls_mask_head.occ_cls__mlc_layer2.",
                "roi_heads.occ_cls_mask_head.predictor.",
                "roi_heads.extraction_mlc_layer",
            ],
            eval: Box::new(move |vb: &VarBuilder| hom_outputs(&HomHead::load(cfg, &vb.pp("roi_heads"))?, &mask_pooled, &g1)),
        },
    ])
}

fn check(case: &Case, varmap: &VarMap, names: &[String]) -> Result<ModuleResult> {
    let vb = VarBuilder::from_varmap(varmap, DType::F64, &Device::Cpu);
    let outs0 = (case.eval)(&vb)?;
    let weights: Vec<Tensor> = outs0.iter().enumerate().map(|(k, o)| pseudo_random_like(o, k as u64)).collect::<Result<_>>()?;
    let mut f0 = Tensor::zeros((), DType::F64, &Device::Cpu)?;
    for (o, r) in outs0.iter().zip(&weights) {
        f0 = (f0 + (o * r)?.sum_all()?)?;
    }
    // f(θ+h) − f(θ−h) as Σ R ⊙ (out₊ − out₋): the outputs are differenced element by element
    // (exactly, they are close) before the sum, whose rounding would otherwise swamp the step.
    let difference = |plus: &[Tensor], minus: &[Tensor]| -> Result<f64> {
        let mut d = 0.0;
        for ((p, m), r) in plus.iter().zip(minus).zip(&weights) {
            d += ((p.detach() - m.detach())? * r)?.sum_all()?.to_scalar::<f64>()?;
        }
        Ok(d)
    };
    let grads = f0.backward()?;
    let vars = varmap.data().lock().expect("var map").clone();
    let mut checked: Vec<&String> = names.iter().filter(|n| case.prefixes.iter().any(|p| n.starts_with(p)) && !n.contains(".norm.")).collect();
    checked.sort();
    ensure!(!checked.is_empty(), "no parameter matches {:?}", case.prefixes);
    let mut samples = Vec::new();
    let mut scale: f64 = 0.0;
    for name in &checked {
        let var = vars.get(*name).with_context(|| format!("{name} is not a variable"))?;
        let grad = match grads.get(var.as_tensor()) {
            Some(g) => g.flatten_all()?.to_vec1::<f64>()?,
            None => vec![0.0; var.as_tensor().elem_count()],
        };
        scale = grad.iter().fold(scale, |m, g| m.max(g.abs()));
        let n = grad.len();
        let argmax = (0..n).max_by(|&a, &b| grad[a].abs().total_cmp(&grad[b].abs())).unwrap_or(0);
        let mut picks = vec![argmax, (hash(name) as usize) % n];
        picks.dedup();
        for index in picks {
            let original = var.as_tensor().flatten_all()?.to_vec1::<f64>()?;
            let at = |delta: f64| -> Result<Vec<Tensor>> {
                let mut v = original.clone();
                v[index] += delta;
                var.set(&Tensor::from_vec(v, var.as_tensor().shape(), &Device::Cpu)?)?;
                (case.eval)(&vb)
            };
            let (plus, minus) = (at(STEP)?, at(-STEP)?);
            var.set(&Tensor::from_vec(original, var.as_tensor().shape(), &Device::Cpu)?)?;
            let fd = difference(&plus, &minus)? / (2.0 * STEP);
            samples.push(Sample { tensor: (*name).clone(), index, autograd: grad[index], finite_difference: fd, step: STEP });
        }
    }
    Ok(ModuleResult { module: case.module, tensors: checked.len(), samples, scale })
}

/// Deterministic values in [-1, 1) of `t`'s shape (splitmix64 of the element index).
fn pseudo_random_like(t: &Tensor, stream: u64) -> Result<Tensor> {
    let n = t.elem_count();
    let v: Vec<f64> = (0..n as u64).map(|i| crate::recipe::uniform(0x5eed ^ stream.wrapping_mul(0x9E37_79B9), i) as f64).collect();
    Ok(Tensor::from_vec(v, t.shape(), t.device())?)
}

fn hash(s: &str) -> u64 {
    crate::recipe::fnv1a64(s)
}
