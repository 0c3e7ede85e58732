//! Stage-fed parity of the box branch (spec §6, §7) and the mask pooler against the golden
//! fixtures: every stage is fed the reference's own input tensors.

use anyhow::{bail, Context, Result};
use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use std::collections::HashMap;
use uoais::config::{presets, UoaisConfig};
use uoais::modeling::box_regression::{boxes_from_tensor, boxes_to_tensor};
use uoais::modeling::poolers::RoiPooler;
use uoais::modeling::roi_heads::fast_rcnn::{
    decode_rows, inference_single_image, select_rows, softmax_rows, BoxBranch,
};
use uoais_dev::fixture::{compare, test_fixture_dir, Fixture, REL_TOL};
use uoais::util::trace::Trace;

struct Checker {
    failures: Vec<String>,
}

impl Checker {
    fn float(&mut self, name: &str, ours: &Tensor, reference: &Tensor) -> Result<()> {
        let c = compare(name, ours, reference, REL_TOL)?;
        println!("{c}");
        if !c.ok() {
            self.failures.push(c.to_string());
        }
        Ok(())
    }

    fn exact(&mut self, name: &str, ours: &Tensor, reference: &Tensor) -> Result<()> {
        let a = ours.to_dtype(DType::I64)?.flatten_all()?.to_vec1::<i64>()?;
        let b = reference.to_dtype(DType::I64)?.flatten_all()?.to_vec1::<i64>()?;
        let differing = if a.len() == b.len() { a.iter().zip(&b).filter(|(x, y)| x != y).count() } else { usize::MAX };
        println!("{name:<36} {:<18} differing {differing}", format!("{:?}", reference.dims()));
        if differing != 0 {
            self.failures.push(format!("{name}: {differing} differing elements (ours {a:?}, ref {b:?})"));
        }
        Ok(())
    }
}

fn load_roi_heads(fx: &Fixture) -> Result<VarBuilder<'static>> {
    let path = fx.path("model_final.pth");
    let tensors = candle_core::pickle::read_all_with_key(&path, Some("model"))
        .with_context(|| format!("reading {}", path.display()))?;
    let map: HashMap<String, Tensor> = tensors.into_iter().collect();
    Ok(VarBuilder::from_tensors(map, DType::F32, &Device::Cpu).pp("roi_heads"))
}

fn image_hw(fx: &Fixture) -> Result<(usize, usize)> {
    let (h, w, _) = fx.get("input.rgb_bgr_uint8")?.dims3()?;
    Ok((h, w))
}

fn rows(t: &Tensor) -> Result<Vec<Vec<f32>>> {
    Ok(t.to_vec2::<f32>()?)
}

fn rows_tensor(r: &[Vec<f32>]) -> Result<Tensor> {
    let cols = r.first().map_or(0, |x| x.len());
    Ok(Tensor::from_vec(r.iter().flatten().copied().collect::<Vec<f32>>(), (r.len(), cols), &Device::Cpu)?)
}

fn check_fixture(name: &str, cfg: UoaisConfig) -> Result<()> {
    let fx = Fixture::open(&test_fixture_dir(name))?;
    let mut ck = Checker { failures: Vec::new() };
    println!("== {name}");
    let branch = BoxBranch::load(&cfg, load_roi_heads(&fx)?)?;
    let features: Vec<Tensor> =
        ["fpn.p2", "fpn.p3", "fpn.p4", "fpn.p5"].iter().map(|n| fx.get(n).cloned()).collect::<Result<_>>()?;
    let proposals = boxes_from_tensor(fx.get("rpn.proposals.boxes")?)?;
    let hw = image_hw(&fx)?;

    // Pooler: levels exact, pooled features (the reference keeps the first rows only).
    ck.exact("box.pooler_level", &branch.pooler.levels_tensor(&proposals)?, fx.get("box.pooler_level")?)?;
    let t0 = std::time::Instant::now();
    let pooled = branch.pooler.forward(&features, &proposals)?;
    println!("  (box pooler on {} proposals: {:?})", proposals.len(), t0.elapsed());
    let ref_pooled = fx.get("box.pooled")?;
    let kept = ref_pooled.dim(0)?;
    ck.float("box.pooled", &pooled.narrow(0, 0, kept)?, ref_pooled)?;

    // Head: on the reference's pooled rows, and on ours.
    let (head_on_ref, _) = branch.head.forward(ref_pooled)?;
    ck.float("box.head_out (ref pooled)", &head_on_ref, fx.get("box.head_out")?)?;
    let (head_out, g1) = branch.head.forward(&pooled)?;
    ck.float("box.head_out (our pooled)", &head_out.narrow(0, 0, kept)?, fx.get("box.head_out")?)?;

    // Predictor on our full head output (the reference stores all rows of these).
    let (logits, deltas) = branch.predictor.forward(&head_out)?;
    ck.float("box.class_logits", &logits, fx.get("box.class_logits")?)?;
    ck.float("box.deltas", &deltas, fx.get("box.deltas")?)?;
    let (logits_on_ref, _) = branch.predictor.forward(&head_on_ref)?;
    ck.float("box.class_logits (ref head_out)", &logits_on_ref, &fx.get("box.class_logits")?.narrow(0, 0, kept)?)?;

    // Decoding and softmax from the reference logits / deltas.
    let ref_logits = fx.get("box.class_logits")?;
    let ref_deltas = fx.get("box.deltas")?;
    let decoded = decode_rows(&rows(ref_deltas)?, &proposals, cfg.box_head.bbox_reg_weights);
    ck.float("box.decoded", &rows_tensor(&decoded)?, fx.get("box.decoded")?)?;
    let probs = softmax_rows(&rows(ref_logits)?);
    ck.float("box.probs", &rows_tensor(&probs)?, fx.get("box.probs")?)?;

    // Inference from the reference logits / deltas / proposals.
    let det = inference_single_image(
        ref_logits,
        ref_deltas,
        &proposals,
        hw,
        cfg.roi_heads.score_thresh_test,
        cfg.roi_heads.nms_thresh_test,
        cfg.roi_heads.detections_per_image,
        cfg.box_head.bbox_reg_weights,
    )?;
    let mut trace = Trace::on();
    det.record(&mut trace)?;
    for n in ["det.proposal_index", "det.classes"] {
        ck.exact(n, trace.get(n).context(n)?, fx.get(n)?)?;
    }
    for n in ["det.boxes", "det.scores"] {
        let ours = trace.get(n).context(n)?;
        let reference = fx.get(n)?;
        if ours.dims() != reference.dims() {
            bail!("{name}: {n} shape {:?} vs reference {:?}", ours.dims(), reference.dims());
        }
        ck.float(n, ours, reference)?;
    }
    ck.float("det.box_head_conv1", &select_rows(&g1, &det.proposal_index)?, fx.get("det.box_head_conv1")?)?;

    // Mask pooler on the reference detection boxes.
    let mask_pooler = RoiPooler::for_mask_head(&cfg.mask_head)?;
    let det_boxes = boxes_from_tensor(fx.get("det.boxes")?)?;
    ck.exact("mask.pooler_level", &mask_pooler.levels_tensor(&det_boxes)?, fx.get("mask.pooler_level")?)?;
    ck.float("mask.pooled", &mask_pooler.forward(&features, &det_boxes)?, fx.get("mask.pooled")?)?;

    // The integrated branch from fpn + proposals: same detections, same traces.
    let mut trace = Trace::on();
    let out = branch.forward(&features, &proposals, hw, &mut trace)?;
    ck.exact("box_branch det.proposal_index", trace.get("det.proposal_index").context("trace")?, fx.get("det.proposal_index")?)?;
    ck.float("box_branch det.boxes", &boxes_to_tensor(&out.detections.boxes, &Device::Cpu)?, fx.get("det.boxes")?)?;
    ck.float("box_branch det.box_head_conv1", &out.det_conv1, fx.get("det.box_head_conv1")?)?;
    ck.float("box_branch box.probs", trace.get("box.probs").context("trace")?, fx.get("box.probs")?)?;

    if !ck.failures.is_empty() {
        bail!("{name}: {} comparisons failed:\n{}", ck.failures.len(), ck.failures.join("\n"));
    }
    Ok(())
}

#[test]
fn box_branch_parity_tiny_rgbd() -> Result<()> {
    check_fixture("tiny_rgbd", presets::tiny_rgbd())
}

#[test]
fn box_branch_parity_tiny_depth() -> Result<()> {
    check_fixture("tiny_depth", presets::tiny_depth())
}

