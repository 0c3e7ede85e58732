//! Stage-fed parity of the HOM head (F_B, visible → amodal → occlusion) against the golden
//! fixtures, plus a check that every checkpoint weight of these modules is consumed.

use anyhow::{Context, Result};
use candle_core::{DType, Device, Shape, Tensor};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::VarBuilder;
use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex};
use uoais::config::{presets, UoaisConfig};
use uoais::modeling::roi_heads::amodal_mask_head::AmodalMaskHead;
use uoais::modeling::roi_heads::hom::HomHead;
use uoais::modeling::roi_heads::mlc::MlcFeatureExtractor;
use uoais::modeling::roi_heads::occlusion_head::OcclusionHead;
use uoais::modeling::roi_heads::visible_mask_head::VisibleMaskHead;
use uoais_dev::fixture::{compare, test_fixture_dir, Fixture, REL_TOL};
use uoais::util::trace::Trace;

/// A tensor map that remembers which names were read.
struct Recording {
    tensors: HashMap<String, Tensor>,
    used: Arc<Mutex<HashSet<String>>>,
}

impl SimpleBackend for Recording {
    fn get(&self, s: Shape, name: &str, _: candle_nn::Init, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        let t = self.get_unchecked(name, dtype, dev)?;
        if t.shape() != &s {
            candle_core::bail!("{name}: checkpoint shape {:?}, model expects {:?}", t.dims(), s.dims());
        }
        Ok(t)
    }
    fn get_unchecked(&self, name: &str, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        let t = self.tensors.get(name).ok_or_else(|| candle_core::Error::Msg(format!("checkpoint has no {name}")))?;
        self.used.lock().expect("lock").insert(name.to_string());
        t.to_dtype(dtype)?.to_device(dev)
    }
    fn contains_tensor(&self, name: &str) -> bool {
        self.tensors.contains_key(name)
    }
}

struct Setup {
    fixture: Fixture,
    cfg: UoaisConfig,
    vb: VarBuilder<'static>,
    keys: Vec<String>,
    used: Arc<Mutex<HashSet<String>>>,
}

fn setup(name: &str, cfg: UoaisConfig) -> Result<Setup> {
    let fixture = Fixture::open(&test_fixture_dir(name))?;
    let path = fixture.path("model_final.pth");
    let tensors: HashMap<String, Tensor> = candle_core::pickle::read_all_with_key(&path, Some("model"))
        .with_context(|| format!("cannot read {}", path.display()))?
        .into_iter()
        .collect();
    let keys = tensors.keys().cloned().collect();
    let used = Arc::new(Mutex::new(HashSet::new()));
    let backend = Recording { tensors, used: used.clone() };
    let vb = VarBuilder::from_backend(Box::new(backend), DType::F32, Device::Cpu);
    Ok(Setup { fixture, cfg, vb, keys, used })
}

fn check(fails: &mut Vec<String>, name: &str, ours: &Tensor, reference: &Tensor) -> Result<()> {
    let c = compare(name, ours, reference, REL_TOL)?;
    println!("{c}");
    if !c.ok() {
        fails.push(c.to_string());
    }
    Ok(())
}

fn run_fixture(name: &str, cfg: UoaisConfig) -> Result<()> {
    let s = setup(name, cfg)?;
    let fx = &s.fixture;
    let rh = s.vb.pp("roi_heads");
    let hom = HomHead::load(&s.cfg, &rh)?;
    let mut fails = Vec::new();
    println!("== {name}");

    // Every weight of the HOM modules is consumed (strict loading sees no unexpected keys).
    let used = s.used.lock().expect("lock").clone();
    let hom_prefixes =
        ["roi_heads.visible_mask_head.", "roi_heads.amodal_mask_head.", "roi_heads.occ_cls_mask_head.", "roi_heads.extraction_mlc_layer"];
    let mut unused: Vec<_> =
        s.keys.iter().filter(|k| hom_prefixes.iter().any(|p| k.starts_with(p)) && !used.contains(*k)).collect();
    unused.sort();
    assert!(unused.is_empty(), "{name}: checkpoint weights not loaded: {unused:?}");
    let n_hom = s.keys.iter().filter(|k| hom_prefixes.iter().any(|p| k.starts_with(p))).count();
    assert_eq!(n_hom, used.len(), "{name}: the HOM head read weights outside its modules");
    println!("all {n_hom} HOM weights loaded");

    // F_B from the reference box_head.conv1 output of the detections.
    let mut trace = Trace::on();
    let f_b = hom.box_features(fx.get("det.box_head_conv1")?, &mut trace)?.context("MLC is on")?;
    check(&mut fails, "mask.F_B", &f_b, fx.get("mask.F_B")?)?;
    let standalone = MlcFeatureExtractor::load(&rh, s.cfg.backbone.fpn_out_channels, s.cfg.conv)?.forward(fx.get("det.box_head_conv1")?)?;
    check(&mut fails, "mask.F_B (MlcFeatureExtractor)", &standalone, fx.get("mask.F_B")?)?;

    // The whole chain from the reference R_M and F_B.
    let pooled = fx.get("mask.pooled")?;
    let ref_fb = fx.get("mask.F_B")?;
    let mut trace = Trace::on();
    let out = hom.forward(pooled, Some(ref_fb), &mut trace)?;
    let mut compared = 0;
    for (tname, t) in trace.into_tensors() {
        if fx.has(&tname) {
            check(&mut fails, &tname, &t, fx.get(&tname)?)?;
            compared += 1;
        }
    }
    assert!(compared >= 20, "only {compared} traced tensors matched fixture names");
    check(&mut fails, "HomOutput.visible_probs", &out.visible_probs, fx.get("mask.visible.probs")?)?;
    check(&mut fails, "HomOutput.amodal_logits", &out.amodal_logits, fx.get("mask.amodal.logits")?)?;
    let occ_probs = out.occlusion_probs.context("occlusion head ran")?;
    check(&mut fails, "HomOutput.occlusion_probs", &occ_probs, fx.get("mask.occlusion.probs")?)?;

    // Occlusion labels: argmax (first maximum on ties) — exact.
    let labels: Vec<i64> = occ_probs
        .to_vec2::<f32>()?
        .iter()
        .map(|p| i64::from(p[1] > p[0]))
        .collect();
    let ref_labels = fx.get("final.occlusion_labels")?.to_vec1::<i64>()?;
    println!("occlusion labels ours {labels:?}\n                 ref  {ref_labels:?}");
    assert_eq!(labels, ref_labels, "{name}: occlusion labels differ");

    // Each head stage-fed from the reference features of the heads before it.
    let ref_v = fx.get("mask.visible.features")?;
    let ref_a = fx.get("mask.amodal.features")?;
    let order = &s.cfg.hom.prediction_order;
    let pos = |k| order.iter().position(|x| *x == k).expect("head in order");
    use uoais::config::HeadKind::*;
    let mut t = Trace::on();
    let v = VisibleMaskHead::load(&s.cfg, &rh.pp("visible_mask_head"), pos(Visible))?.forward(pooled, Some(ref_fb), &mut t)?;
    check(&mut fails, "stage-fed visible logits", &v.logits, fx.get("mask.visible.logits")?)?;
    let a_in = Tensor::cat(&[pooled, ref_v], 1)?;
    let a = AmodalMaskHead::load(&s.cfg, &rh.pp("amodal_mask_head"), pos(Amodal))?.forward(&a_in, Some(ref_fb), &mut t)?;
    check(&mut fails, "stage-fed amodal logits", &a.logits, fx.get("mask.amodal.logits")?)?;
    check(&mut fails, "stage-fed amodal features", &a.features, ref_a)?;
    let o_in = Tensor::cat(&[pooled, ref_v, ref_a], 1)?;
    let o = OcclusionHead::load(&s.cfg, &rh.pp("occ_cls_mask_head"), pos(Occlusion))?.forward(&o_in, Some(ref_fb), &mut t)?;
    check(&mut fails, "stage-fed occlusion logits", &o.logits, fx.get("mask.occlusion.logits")?)?;
    check(&mut fails, "stage-fed occlusion deconv_out", &o.features, fx.get("mask.occlusion.deconv_out")?)?;

    assert!(fails.is_empty(), "{name}: {} comparisons failed:\n{}", fails.len(), fails.join("\n"));
    Ok(())
}

#[test]
fn hom_parity_tiny_rgbd() -> Result<()> {
    run_fixture("tiny_rgbd", presets::tiny_rgbd())
}

#[test]
fn hom_parity_tiny_depth() -> Result<()> {
    run_fixture("tiny_depth", presets::tiny_depth())
}

#[test]
fn empty_detections_give_empty_outputs() -> Result<()> {
    let s = setup("tiny_rgbd", presets::tiny_rgbd())?;
    let hom = HomHead::load(&s.cfg, &s.vb.pp("roi_heads"))?;
    let c = s.cfg.backbone.fpn_out_channels;
    let empty = Tensor::zeros((0, c, 14, 14), DType::F32, &Device::Cpu)?;
    let mut trace = Trace::off();
    let f_b = hom.box_features(&Tensor::zeros((0, c, 7, 7), DType::F32, &Device::Cpu)?, &mut trace)?;
    assert_eq!(f_b.as_ref().map(|t| t.dims().to_vec()), Some(vec![0, c, 14, 14]));
    let out = hom.forward(&empty, f_b.as_ref(), &mut trace)?;
    assert_eq!(out.visible_probs.dims(), [0, 1, 28, 28]);
    assert_eq!(out.amodal_logits.dims(), [0, 1, 28, 28]);
    assert_eq!(out.occlusion_probs.map(|t| t.dims().to_vec()), Some(vec![0, 2]));
    Ok(())
}

#[test]
fn inconsistent_switches_are_errors() -> Result<()> {
    let mut cfg = presets::tiny_rgbd();
    cfg.hom.occ_cls_at_mask = false; // order still lists O
    let s = setup("tiny_rgbd", cfg)?;
    assert!(HomHead::load(&s.cfg, &s.vb.pp("roi_heads")).is_err());
    let mut cfg = presets::tiny_rgbd();
    cfg.hom.guidance_type = "add".into();
    cfg.hom.no_dense_guidance = true;
    let s = setup("tiny_rgbd", cfg)?;
    assert!(HomHead::load(&s.cfg, &s.vb.pp("roi_heads")).is_err());
    Ok(())
}

/// Builds the HOM head with fresh weights for a switch combination and runs it on random input.
fn build_variant(cfg: &UoaisConfig) -> Result<(HomHead, Vec<String>)> {
    let varmap = candle_nn::VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let hom = HomHead::load(cfg, &vb.pp("roi_heads"))?;
    let mut names: Vec<String> = varmap.data().lock().expect("lock").keys().cloned().collect();
    names.sort();
    Ok((hom, names))
}

fn run_variant(cfg: &UoaisConfig) -> Result<uoais::modeling::roi_heads::hom::HomOutput> {
    let (hom, _) = build_variant(cfg)?;
    let c = cfg.backbone.fpn_out_channels;
    let pooled = Tensor::randn(0f32, 1.0, (3, c, 14, 14), &Device::Cpu)?;
    let mut trace = Trace::off();
    let f_b = hom.box_features(&Tensor::randn(0f32, 1.0, (3, c, 7, 7), &Device::Cpu)?, &mut trace)?;
    Ok(hom.forward(&pooled, f_b.as_ref(), &mut trace)?)
}

fn weight_dims(cfg: &UoaisConfig, name: &str) -> Result<Vec<usize>> {
    let varmap = candle_nn::VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    HomHead::load(cfg, &vb.pp("roi_heads"))?;
    let data = varmap.data().lock().expect("lock");
    Ok(data.get(name).with_context(|| format!("no {name}"))?.dims().to_vec())
}

#[test]
fn hom_switch_variants_build_and_run() -> Result<()> {
    use uoais::config::HeadKind::*;
    let base = presets::tiny_rgbd();
    let c = base.backbone.fpn_out_channels;
    let shapes_ok = |o: &uoais::modeling::roi_heads::hom::HomOutput, occ: bool| {
        assert_eq!(o.visible_probs.dims(), [3, 1, 28, 28]);
        assert_eq!(o.amodal_probs.dims(), [3, 1, 28, 28]);
        assert_eq!(o.occlusion_probs.as_ref().map(|t| t.dims().to_vec()), occ.then(|| vec![3, 2]));
    };

    // Official: dense concat, V A O — guidance widths 1C, 2C, 3C; names as in the state dict.
    let (_, names) = build_variant(&base)?;
    let (_, names_fixture) = {
        let s = setup("tiny_rgbd", base.clone())?;
        HomHead::load(&s.cfg, &s.vb.pp("roi_heads"))?;
        let mut u: Vec<String> = s.used.lock().expect("lock").iter().cloned().collect();
        u.sort();
        ((), u)
    };
    assert_eq!(names, names_fixture, "fresh weights and checkpoint weights differ in names");
    shapes_ok(&run_variant(&base)?, true);

    // Order V, O, A: A gets [R_M, F_V, deconv(F_O)] (3C) and O's guidance is 2C wide.
    let mut cfg = base.clone();
    cfg.hom.prediction_order = vec![Visible, Occlusion, Amodal];
    assert_eq!(weight_dims(&cfg, "roi_heads.amodal_mask_head.amodal_guidance_layer0.weight")?, [3 * c, 3 * c, 3, 3]);
    assert_eq!(weight_dims(&cfg, "roi_heads.occ_cls_mask_head.occlusion_guidance_layer0.weight")?, [2 * c, 2 * c, 3, 3]);
    shapes_ok(&run_variant(&cfg)?, true);

    // Concat without dense guidance: widths 1C (V), 2C (A, O).
    let mut cfg = base.clone();
    cfg.hom.no_dense_guidance = true;
    assert_eq!(weight_dims(&cfg, "roi_heads.occ_cls_mask_head.occlusion_guidance_layer0.weight")?, [2 * c, 2 * c, 3, 3]);
    shapes_ok(&run_variant(&cfg)?, true);

    // Add guidance and HOM off: no guidance convs at all.
    for (hier, kind) in [(true, "add"), (false, "concat")] {
        let mut cfg = base.clone();
        cfg.hom.hierarchical = hier;
        cfg.hom.guidance_type = kind.into();
        let (_, names) = build_variant(&cfg)?;
        assert!(!names.iter().any(|n| n.contains("guidance")), "{kind}/{hier}: unexpected guidance convs");
        shapes_ok(&run_variant(&cfg)?, true);
    }

    // MLC off: no F_B branch (the per-head MLC convs still exist, as in the reference).
    let mut cfg = base.clone();
    cfg.hom.multi_level_coding = false;
    let (hom, names) = build_variant(&cfg)?;
    assert!(hom.mlc.is_none() && !names.iter().any(|n| n.contains("extraction_mlc")));
    assert!(names.iter().any(|n| n.contains("visible_mlc_layer0")));
    shapes_ok(&run_variant(&cfg)?, true);

    // No occlusion head (Amodal Mask R-CNN style): order V, A.
    let mut cfg = base.clone();
    cfg.hom.occ_cls_at_mask = false;
    cfg.hom.prediction_order = vec![Visible, Amodal];
    let (_, names) = build_variant(&cfg)?;
    assert!(!names.iter().any(|n| n.contains("occ_cls")));
    shapes_ok(&run_variant(&cfg)?, false);
    Ok(())
}

