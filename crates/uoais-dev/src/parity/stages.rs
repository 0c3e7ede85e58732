//! The parity stages, each fed the reference's own input.

use super::report::{Check, ParityReport};
use super::ParityRun;
use uoais::modeling::box_regression::boxes_from_tensor;
use uoais::modeling::proposal_generator::find_top_proposals::{decode_proposals, find_top_rpn_proposals};
use uoais::modeling::proposal_generator::layout::{
    deltas_of_image, flatten_anchor_deltas, flatten_objectness_logits, logits_of_image,
};
use uoais::modeling::roi_heads::fast_rcnn::{decode_rows, inference_single_image, select_rows, softmax_rows};
use uoais::structures::boxes::iou;
use uoais::structures::bitmask::BitMask;
use uoais::postprocess::detector_postprocess::postprocess as run_postprocess;
use uoais::structures::RawDetections;
use uoais::structures::instances::AmodalInstances;
use uoais::predictor::Predictor;
use uoais::preprocess::image::ImageU8;
use uoais::preprocess::input::{prepare_with, ModelInput};
use uoais::preprocess::io::{read_depth, read_rgb, DepthScale};
use crate::fixture::{compare, Fixture, REL_TOL};
use uoais::util::trace::Trace;
use anyhow::{bail, Context, Result};
use candle_core::{DType, Device, Tensor};

/// Masks compared by IoU must reach this (the reference differs by ~10 pixels between runs).
pub const MASK_IOU: f64 = 0.995;
/// End-to-end instance matching: box and mask IoU.
pub const E2E_IOU: f64 = 0.98;
/// Proposals whose logits differ by less than this may swap order (near-ties, golden README).
const LOGIT_TIE: f32 = 1e-4;
/// Trimmed fixtures keep this many rows of `box.pooled` / `box.head_out`.
const TRIMMED_ROWS_NOTE: &str = "trimmed rows";

pub struct Ctx<'a> {
    fx: &'a Fixture,
    predictor: &'a Predictor,
    report: ParityReport,
    tensors: Vec<(String, Tensor)>,
    image_size: (usize, usize),
}

impl<'a> Ctx<'a> {
    pub fn new(fx: &'a Fixture, predictor: &'a Predictor) -> Self {
        let (w, h) = predictor.input_spec().img_size;
        Ctx { fx, predictor, report: ParityReport::default(), tensors: Vec::new(), image_size: (h, w) }
    }

    pub fn finish(self) -> ParityRun {
        ParityRun { report: self.report, tensors: self.tensors }
    }

    fn reference(&self, name: &str) -> Result<&Tensor> {
        self.fx.get(name)
    }

    /// Whether the fixture has every tensor (or file) a stage needs; if not, the stage is
    /// listed as skipped with the first missing one.
    fn needs(&mut self, stage: &str, tensors: &[String], files: &[&str]) -> bool {
        let missing = tensors.iter().find(|t| !self.fx.has(t)).cloned().or_else(|| files.iter().find(|f| !self.fx.path(f).is_file()).map(|f| f.to_string()));
        match missing {
            None => true,
            Some(m) => {
                self.report.push(Check::Skipped { name: stage.to_string(), reason: format!("not in fixture: {m}") });
                false
            }
        }
    }

    /// Records our tensor; true if the fixture has a reference for it (else a skip is listed).
    fn has_reference(&mut self, name: &str, ours: &Tensor) -> bool {
        self.tensors.push((name.to_string(), ours.clone()));
        if self.fx.has(name) {
            return true;
        }
        self.report.push(Check::Skipped { name: name.to_string(), reason: "not in fixture".into() });
        false
    }

    /// Compares a float tensor (first `rows` rows when the fixture was trimmed to fewer).
    fn float(&mut self, name: &str, ours: &Tensor) -> Result<()> {
        if !self.has_reference(name, ours) {
            return Ok(());
        }
        let reference = self.reference(name)?.clone();
        let ours_cmp = match (ours.dims().first(), reference.dims().first()) {
            (Some(&n), Some(&r)) if ours.rank() > 1 && r < n => ours.narrow(0, 0, r)?,
            _ => ours.clone(),
        };
        let mut c = compare(name, &ours_cmp, &reference, REL_TOL)?;
        if ours_cmp.dims() != ours.dims() {
            c.name = format!("{name} ({TRIMMED_ROWS_NOTE})");
        }
        self.report.push(Check::Float(c));
        Ok(())
    }

    /// Compares an integer / uint8 tensor element for element.
    fn exact(&mut self, name: &str, ours: &Tensor) -> Result<()> {
        if !self.has_reference(name, ours) {
            return Ok(());
        }
        let reference = self.reference(name)?;
        if ours.dims() != reference.dims() {
            bail!("{name}: shape {:?} differs from the reference {:?}", ours.dims(), reference.dims());
        }
        let a = ours.to_dtype(DType::F64)?.flatten_all()?.to_vec1::<f64>()?;
        let b = reference.to_dtype(DType::F64)?.flatten_all()?.to_vec1::<f64>()?;
        let differing = a.iter().zip(&b).filter(|(x, y)| x != y).count();
        self.report.push(Check::Exact { name: name.to_string(), shape: ours.dims().to_vec(), differing });
        Ok(())
    }

    /// Checks every traced tensor the fixture also has (integers exactly, floats by the rule).
    fn traced(&mut self, trace: Trace, prefix: &str) -> Result<()> {
        for (name, t) in trace.into_tensors() {
            if !name.starts_with(prefix) || !self.fx.has(&name) {
                continue;
            }
            if self.reference(&name)?.dtype().is_float() {
                self.float(&name, &t)?;
            } else {
                self.exact(&name, &t)?;
            }
        }
        Ok(())
    }

    fn ref_boxes(&self, name: &str) -> Result<Vec<[f32; 4]>> {
        Ok(boxes_from_tensor(self.reference(name)?)?)
    }

    fn ref_levels(&self, prefix: &str, levels: std::ops::RangeInclusive<usize>) -> Result<Vec<Tensor>> {
        levels.map(|k| Ok(self.reference(&format!("{prefix}{k}"))?.clone())).collect()
    }

    fn ref_masks(&self, name: &str) -> Result<Vec<BitMask>> {
        let t = self.reference(name)?;
        let (n, h, wb) = t.dims3()?;
        let (_, w) = self.image_size;
        let bytes = t.flatten_all()?.to_vec1::<u8>()?;
        (0..n)
            .map(|i| BitMask::from_packbits(&bytes[i * h * wb..(i + 1) * h * wb], h, w).context(name.to_string()))
            .collect()
    }
}

/// `prefix2`, `prefix3`, … for the given levels.
fn levels(prefix: &str, range: std::ops::RangeInclusive<usize>) -> Vec<String> {
    range.map(|k| format!("{prefix}{k}")).collect()
}

fn image_tensor(img: &ImageU8) -> Result<Tensor> {
    Ok(Tensor::from_vec(img.data.clone(), (img.height, img.width, img.channels), &Device::Cpu)?)
}

fn image_from_tensor(t: &Tensor) -> Result<ImageU8> {
    let (h, w, c) = t.dims3()?;
    Ok(ImageU8::new(h, w, c, t.flatten_all()?.to_vec1::<u8>()?)?)
}

/// rgb.png / depth.png → the uint8 images the network sees.
pub fn preprocess(ctx: &mut Ctx) -> Result<()> {
    if !ctx.needs("preprocess", &[], &["rgb.png", "depth.png"]) {
        return Ok(());
    }
    let spec = ctx.predictor.input_spec();
    let rgb = read_rgb(&ctx.fx.path("rgb.png"))?;
    let depth = read_depth(&ctx.fx.path("depth.png"), DepthScale::Auto)?;
    let rgb = spec.layout.needs_colour().then_some(&rgb);
    let input = prepare_with(rgb, Some(&depth), spec)?;
    if let Some(bgr) = &input.bgr {
        ctx.exact("input.rgb_bgr_uint8", &image_tensor(bgr)?)?;
    }
    if let Some(d) = &input.depth {
        ctx.exact("input.depth_normalized_uint8", &image_tensor(d)?)?;
    }
    Ok(())
}

/// The reference's uint8 input → backbone stages; the reference's FPN inputs → p2..p6 (or, for
/// a fixture without them, our own: the FPN chained from the input).
pub fn backbone(ctx: &mut Ctx) -> Result<()> {
    let spec = ctx.predictor.input_spec();
    let mut inputs = Vec::new();
    if spec.layout.needs_colour() {
        inputs.push("input.rgb_bgr_uint8".to_string());
    }
    if spec.layout.needs_depth() {
        inputs.push("input.depth_normalized_uint8".to_string());
    }
    if !ctx.needs("backbone", &inputs, &[]) {
        return Ok(());
    }
    let (h, w) = ctx.image_size;
    let input = ModelInput {
        height: h,
        width: w,
        layout: spec.layout,
        bgr: spec.layout.needs_colour().then(|| image_from_tensor(ctx.reference("input.rgb_bgr_uint8")?)).transpose()?,
        depth: spec.layout.needs_depth().then(|| image_from_tensor(ctx.reference("input.depth_normalized_uint8")?)).transpose()?,
    };
    let x = input.to_tensor_with(spec, ctx.predictor.device())?;
    let net = ctx.predictor.net();
    let mut trace = Trace::on();
    let ours = net.backbone.bottom_up(&x, &mut trace)?;
    ctx.traced(trace, "backbone.")?;

    let has_levels = |prefix: &str| (2..=5).all(|k| ctx.fx.has(&format!("{prefix}{k}")));
    let fpn_inputs = if has_levels("backbone.fused.res") {
        ctx.ref_levels("backbone.fused.res", 2..=5)?
    } else if has_levels("backbone.res") {
        ctx.ref_levels("backbone.res", 2..=5)?
    } else {
        ctx.report.push(Check::Skipped { name: "fpn (fed the reference's res2..res5)".into(), reason: "not in fixture: checked chained from the input".into() });
        ours
    };
    let mut trace = Trace::on();
    net.backbone.fpn().forward(&fpn_inputs, &mut trace)?;
    ctx.traced(trace, "fpn.")
}

/// Reference p2..p6 → RPN head; reference head outputs → decoded boxes and proposals.
pub fn rpn(ctx: &mut Ctx) -> Result<()> {
    if !ctx.needs("rpn", &levels("fpn.p", 2..=6), &[]) {
        return Ok(());
    }
    let net = ctx.predictor.net();
    let features = ctx.ref_levels("fpn.p", 2..=6)?;
    let out = net.rpn.predict(&features)?;
    for (k, (logits, deltas)) in out.objectness_logits.iter().zip(&out.anchor_deltas).enumerate() {
        ctx.float(&format!("rpn.objectness_logits.p{}", k + 2), logits)?;
        ctx.float(&format!("rpn.anchor_deltas.p{}", k + 2), deltas)?;
    }
    for (k, a) in out.anchors.iter().enumerate() {
        ctx.float(&format!("rpn.anchors.p{}", k + 2), &uoais::modeling::box_regression::boxes_to_tensor(a, &Device::Cpu)?)?;
    }
    let mut head_outputs = levels("rpn.objectness_logits.p", 2..=6);
    head_outputs.extend(levels("rpn.anchor_deltas.p", 2..=6));
    if !ctx.needs("rpn decoding and proposals (fed the reference's head outputs)", &head_outputs, &[]) {
        return Ok(());
    }
    let mut logits = Vec::new();
    let mut deltas = Vec::new();
    for k in 2..=6 {
        logits.push(logits_of_image(&flatten_objectness_logits(ctx.reference(&format!("rpn.objectness_logits.p{k}"))?)?, 0)?);
        deltas.push(deltas_of_image(&flatten_anchor_deltas(ctx.reference(&format!("rpn.anchor_deltas.p{k}"))?, 4)?, 0)?);
    }
    let decoded = decode_proposals(net.rpn.box_transform(), &out.anchors, &deltas);
    for (k, d) in decoded.iter().enumerate() {
        ctx.float(&format!("rpn.decoded_boxes.p{}", k + 2), &uoais::modeling::box_regression::boxes_to_tensor(d, &Device::Cpu)?)?;
    }
    let rc = &net.config().rpn;
    let proposals = ["rpn.proposals.boxes".to_string(), "rpn.proposals.objectness_logits".to_string()];
    if !ctx.needs("rpn.proposals (from ref head outputs)", &proposals, &[]) {
        return Ok(());
    }
    let props = find_top_rpn_proposals(
        &out.anchors,
        &logits,
        &deltas,
        ctx.image_size,
        rc.pre_nms_topk_test,
        rc.post_nms_topk_test,
        rc.nms_thresh,
        rc.min_size,
    );
    let ref_boxes = ctx.ref_boxes("rpn.proposals.boxes")?;
    let ref_logits = ctx.reference("rpn.proposals.objectness_logits")?.to_vec1::<f32>()?;
    let box_tol = (REL_TOL * max_abs(&ref_boxes).max(1.0)) as f32;
    let matched = match_rows(&ref_boxes, &ref_logits, &props.boxes, &props.objectness_logits, box_tol);
    ctx.report.push(Check::Matched {
        name: "rpn.proposals (from ref head outputs)".into(),
        matched,
        expected: ref_boxes.len(),
        ours: props.boxes.len(),
        detail: format!("logit tie window {LOGIT_TIE}, box tol {box_tol:.3} px"),
    });
    let (b, l) = props.to_tensors(&Device::Cpu)?;
    ctx.tensors.push(("rpn.proposals.boxes".into(), b));
    ctx.tensors.push(("rpn.proposals.objectness_logits".into(), l));
    Ok(())
}

fn max_abs(boxes: &[[f32; 4]]) -> f64 {
    boxes.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs() as f64))
}

/// One-to-one matching of proposal rows: same box within `box_tol`, logits within the tie window.
fn match_rows(ref_boxes: &[[f32; 4]], ref_logits: &[f32], boxes: &[[f32; 4]], logits: &[f32], box_tol: f32) -> usize {
    let mut used = vec![false; boxes.len()];
    let mut matched = 0;
    for (rb, rl) in ref_boxes.iter().zip(ref_logits) {
        let hit = (0..boxes.len()).find(|&j| {
            !used[j]
                && (logits[j] - rl).abs() <= LOGIT_TIE * rl.abs().max(1.0)
                && boxes[j].iter().zip(rb).all(|(a, b)| (a - b).abs() <= box_tol)
        });
        if let Some(j) = hit {
            used[j] = true;
            matched += 1;
        }
    }
    matched
}

/// Reference FPN + proposals → box branch; reference head outputs → detections (for a fixture
/// without them: our head outputs, the detections chained from the reference's proposals).
pub fn box_branch(ctx: &mut Ctx) -> Result<()> {
    let mut inputs = levels("fpn.p", 2..=5);
    inputs.push("rpn.proposals.boxes".into());
    if !ctx.needs("box branch", &inputs, &[]) {
        return Ok(());
    }
    let net = ctx.predictor.net();
    let branch = &net.box_branch;
    let cfg = net.config();
    let features = ctx.ref_levels("fpn.p", 2..=5)?;
    let proposals = ctx.ref_boxes("rpn.proposals.boxes")?;
    ctx.exact("box.pooler_level", &branch.pooler.levels_tensor(&proposals)?)?;
    let pooled = branch.pooler.forward(&features, &proposals)?;
    ctx.float("box.pooled", &pooled)?;
    if ctx.fx.has("box.pooled") {
        let (head_out_ref_fed, _) = branch.head.forward(ctx.reference("box.pooled")?)?;
        ctx.float("box.head_out", &head_out_ref_fed)?;
    }
    let (head_out, g1) = branch.head.forward(&pooled)?;
    let (class_logits, deltas) = branch.predictor.forward(&head_out)?;
    ctx.float("box.class_logits", &class_logits)?;
    ctx.float("box.deltas", &deltas)?;

    let reference_heads = ctx.fx.has("box.class_logits") && ctx.fx.has("box.deltas");
    let (logits_in, deltas_in) = if reference_heads {
        let ref_logits = ctx.reference("box.class_logits")?.to_vec2::<f32>()?;
        let ref_deltas = ctx.reference("box.deltas")?.to_vec2::<f32>()?;
        let decoded = decode_rows(&ref_deltas, &proposals, cfg.box_head.bbox_reg_weights);
        ctx.float("box.decoded", &Tensor::new(decoded, &Device::Cpu)?)?;
        ctx.float("box.probs", &Tensor::new(softmax_rows(&ref_logits), &Device::Cpu)?)?;
        (ctx.reference("box.class_logits")?.clone(), ctx.reference("box.deltas")?.clone())
    } else {
        ctx.report.push(Check::Skipped { name: "det.* (fed the reference's head outputs)".into(), reason: "not in fixture: chained from our box head".into() });
        (class_logits, deltas)
    };
    let det = inference_single_image(
        &logits_in,
        &deltas_in,
        &proposals,
        ctx.image_size,
        cfg.roi_heads.score_thresh_test,
        cfg.roi_heads.nms_thresh_test,
        cfg.roi_heads.detections_per_image,
        cfg.box_head.bbox_reg_weights,
    )?;
    let mut trace = Trace::on();
    det.record(&mut trace)?;
    ctx.traced(trace, "det.")?;
    if !ctx.needs("det.box_head_conv1", &["det.proposal_index".to_string()], &[]) {
        return Ok(());
    }
    let ref_index: Vec<usize> =
        ctx.reference("det.proposal_index")?.to_vec1::<i64>()?.into_iter().map(|i| i as usize).collect();
    ctx.float("det.box_head_conv1", &select_rows(&g1, &ref_index)?)
}

/// Reference FPN + detections → mask pooler; reference R_M and F_B input → the HOM heads.
pub fn mask_heads(ctx: &mut Ctx) -> Result<()> {
    let mut inputs = levels("fpn.p", 2..=5);
    inputs.extend(["det.boxes", "det.box_head_conv1", "mask.pooled"].map(String::from));
    if !ctx.needs("mask heads", &inputs, &[]) {
        return Ok(());
    }
    let net = ctx.predictor.net();
    let features = ctx.ref_levels("fpn.p", 2..=5)?;
    let det_boxes = ctx.ref_boxes("det.boxes")?;
    let mut trace = Trace::on();
    net.mask_pooler.forward_traced(&features, &det_boxes, &mut trace, "mask")?;
    let g1 = ctx.reference("det.box_head_conv1")?.clone();
    net.hom.box_features(&g1, &mut trace)?;
    let f_b = ctx.fx.has("mask.F_B").then(|| ctx.reference("mask.F_B").cloned()).transpose()?;
    net.hom.forward(ctx.reference("mask.pooled")?, f_b.as_ref(), &mut trace)?;
    ctx.traced(trace, "mask.")
}

fn masks_check(name: &str, ours: &[BitMask], reference: &[BitMask]) -> Result<Check> {
    if ours.len() != reference.len() {
        bail!("{name}: {} masks, the reference has {}", ours.len(), reference.len());
    }
    let mut min_iou = 1.0f64;
    let mut differing = 0usize;
    for (a, b) in ours.iter().zip(reference) {
        min_iou = min_iou.min(a.iou(b)?);
        differing += a.xor(b)?.count() as usize;
    }
    Ok(Check::MaskIou { name: name.into(), count: ours.len(), min_iou, differing_pixels: differing, threshold: MASK_IOU })
}

/// Reference head outputs → the final instances (both detector_postprocess stages).
pub fn postprocess(ctx: &mut Ctx) -> Result<()> {
    let inputs = ["det.boxes", "det.scores", "det.classes", "mask.visible.probs", "mask.amodal.probs"].map(String::from);
    if !ctx.needs("postprocess (fed the reference's head outputs)", &inputs, &[]) {
        return Ok(());
    }
    let flat = |t: &Tensor| -> Result<Vec<f32>> { Ok(t.flatten_all()?.to_vec1::<f32>()?) };
    let occlusion = ctx.fx.has("mask.occlusion.probs").then(|| -> Result<Vec<[f32; 2]>> {
        Ok(ctx.reference("mask.occlusion.probs")?.to_vec2::<f32>()?.into_iter().map(|r| [r[0], r[1]]).collect())
    });
    let raw = RawDetections {
        image_size: ctx.image_size,
        boxes: ctx.ref_boxes("det.boxes")?,
        scores: flat(ctx.reference("det.scores")?)?,
        classes: ctx.reference("det.classes")?.to_vec1::<i64>()?,
        mask_size: ctx.reference("mask.visible.probs")?.dim(3)?,
        visible_probs: flat(ctx.reference("mask.visible.probs")?)?,
        amodal_probs: flat(ctx.reference("mask.amodal.probs")?)?,
        occlusion_probs: occlusion.transpose()?,
    };
    let inst = run_postprocess(&raw, ctx.image_size)?;
    final_checks(ctx, &inst, "final")
}

fn final_checks(ctx: &mut Ctx, inst: &AmodalInstances, label: &str) -> Result<()> {
    let dev = Device::Cpu;
    let n = inst.len();
    ctx.float("final.boxes", &uoais::modeling::box_regression::boxes_to_tensor(&inst.boxes, &dev)?)?;
    ctx.float("final.scores", &Tensor::from_vec(inst.scores.clone(), n, &dev)?)?;
    let labels: Vec<i64> = inst.occluded.iter().map(|&o| o as i64).collect();
    ctx.exact("final.occlusion_labels", &Tensor::from_vec(labels, n, &dev)?)?;
    ctx.float("final.occlusion_scores", &Tensor::from_vec(inst.occlusion_scores.clone(), n, &dev)?)?;
    for (kind, ours) in
        [("visible", &inst.visible_masks), ("amodal", &inst.amodal_masks), ("occluded", &inst.invisible_masks)]
    {
        let name = format!("final.{kind}_masks_packbits");
        if !ctx.needs(&format!("{label}.{kind}_masks"), std::slice::from_ref(&name), &[]) {
            continue;
        }
        let reference = ctx.ref_masks(&name)?;
        let check = masks_check(&format!("{label}.{kind}_masks"), ours, &reference)?;
        ctx.report.push(check);
    }
    Ok(())
}

/// rgb.png / depth.png through the whole pipeline; final instances matched one-to-one.
pub fn end_to_end(ctx: &mut Ctx) -> Result<()> {
    let finals = ["final.boxes", "final.visible_masks_packbits", "final.amodal_masks_packbits", "final.occlusion_labels"].map(String::from);
    if !ctx.needs("end-to-end final instances", &finals, &["rgb.png", "depth.png"]) {
        return Ok(());
    }
    let spec = ctx.predictor.input_spec();
    let rgb = read_rgb(&ctx.fx.path("rgb.png"))?;
    let depth = read_depth(&ctx.fx.path("depth.png"), DepthScale::Auto)?;
    let rgb = spec.layout.needs_colour().then_some(&rgb);
    let ours = ctx.predictor.predict(rgb, Some(&depth))?.instances;
    let ref_boxes = ctx.ref_boxes("final.boxes")?;
    let ref_vis = ctx.ref_masks("final.visible_masks_packbits")?;
    let ref_amo = ctx.ref_masks("final.amodal_masks_packbits")?;
    let ref_occ: Vec<i64> = ctx.reference("final.occlusion_labels")?.to_vec1::<i64>()?;
    let mut used = vec![false; ours.len()];
    let mut matched = 0;
    let mut worst = (1.0f64, 1.0f64, 1.0f64);
    let mut pixels = 0u64;
    let (mut our_scores, mut ref_scores) = (Vec::new(), Vec::new());
    let ref_score = ctx.fx.has("final.scores").then(|| ctx.reference("final.scores").and_then(|t| Ok(t.to_vec1::<f32>()?))).transpose()?;
    for i in 0..ref_boxes.len() {
        let best = (0..ours.len())
            .filter(|&j| !used[j])
            .map(|j| (j, iou(&ref_boxes[i], &ours.boxes[j]) as f64))
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let Some((j, box_iou)) = best else { continue };
        let vis = ours.visible_masks[j].iou(&ref_vis[i])?;
        let amo = ours.amodal_masks[j].iou(&ref_amo[i])?;
        if box_iou >= E2E_IOU && vis >= E2E_IOU && amo >= E2E_IOU && (ours.occluded[j] as i64) == ref_occ[i] {
            used[j] = true;
            matched += 1;
            worst = (worst.0.min(box_iou), worst.1.min(vis), worst.2.min(amo));
            pixels += ours.visible_masks[j].xor(&ref_vis[i])?.count() + ours.amodal_masks[j].xor(&ref_amo[i])?.count();
            if let Some(r) = &ref_score {
                our_scores.push(ours.scores[j]);
                ref_scores.push(r[i]);
            }
        }
    }
    if ref_score.is_some() && !our_scores.is_empty() {
        let n = our_scores.len();
        let c = compare("end-to-end matched scores", &Tensor::from_vec(our_scores, n, &Device::Cpu)?, &Tensor::from_vec(ref_scores, n, &Device::Cpu)?, REL_TOL)?;
        ctx.report.push(Check::Float(c));
    }
    ctx.report.push(Check::Matched {
        name: "end-to-end final instances".into(),
        matched,
        expected: ref_boxes.len(),
        ours: ours.len(),
        detail: format!("min IoU box {:.4} visible {:.4} amodal {:.4}, {pixels} mask px differ", worst.0, worst.1, worst.2),
    });
    Ok(())
}
