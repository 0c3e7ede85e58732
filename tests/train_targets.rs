//! Training targets against the official deterministic step (tests/fixtures/train_rgbd):
//! RPN anchor labels and matched GT, ROI candidates, matching, sampled order, foreground
//! selection, 28×28 mask targets and occlusion targets — all exact.
//!
//! `cargo test --release --test train_targets -- --nocapture`

mod common;

use anyhow::{ensure, Result};
use common::train::{train_rgbd_config, LEVELS};
use uoais::modeling::anchor_generator::DefaultAnchorGenerator;
use uoais::modeling::proposal_generator::Proposals;
use uoais::train::gt::mask_bounding_box;
use uoais::train::mask_targets::crop_and_resize;
use uoais::train::roi_targets::RoiLabeler;
use uoais::train::rpn_targets::AnchorLabeler;
use uoais::train::sampling::Shuffle;

fn count_diff<T: PartialEq>(a: &[T], b: &[T]) -> usize {
    a.iter().zip(b).filter(|(x, y)| x != y).count() + a.len().abs_diff(b.len())
}

#[test]
fn gt_boxes_are_the_amodal_mask_boxes() -> Result<()> {
    let fx = common::train::open_step_fixture()?;
    let gt = fx.gt()?;
    for (i, m) in gt.amodal_masks.iter().enumerate() {
        ensure!(mask_bounding_box(m, gt.height, gt.width) == gt.boxes[i], "GT {i}: box differs");
    }
    Ok(())
}

#[test]
fn rpn_anchor_labels_and_matches_are_exact() -> Result<()> {
    let fx = common::train::open_step_fixture()?;
    let cfg = train_rgbd_config();
    let gt = fx.gt()?;
    let sizes: Vec<(usize, usize)> = LEVELS
        .iter()
        .map(|l| {
            let s = fx.shape(&format!("rpn.objectness_logits.{l}")).unwrap();
            (s[2], s[3])
        })
        .collect();
    let gen = DefaultAnchorGenerator::new(&cfg.anchors, &[4, 8, 16, 32, 64])?;
    let per_level = gen.grid_anchors(&sizes);
    let anchors: Vec<[f32; 4]> = per_level.iter().flatten().copied().collect();
    let labeler = AnchorLabeler::new(&cfg.rpn)?;
    let t = labeler.label_and_sample(&anchors, &gt.boxes, &mut Shuffle::Identity);
    let mut start = 0;
    let (mut pos, mut neg, mut ign) = (0, 0, 0);
    for (l, a) in LEVELS.iter().zip(&per_level) {
        let n = a.len();
        let labels = fx.i8(&format!("rpn.anchor_labels.{l}"))?;
        let matched: Vec<usize> = fx.i64(&format!("rpn.matched_gt_index.{l}"))?.iter().map(|&v| v as usize).collect();
        let dl = count_diff(&t.labels[start..start + n], &labels);
        let dm = count_diff(&t.matched_gt[start..start + n], &matched);
        println!("rpn.anchor_labels.{l}: {n} anchors, {dl} label diffs, {dm} matched-index diffs");
        ensure!(dl == 0 && dm == 0, "level {l}: {dl} label / {dm} matched-index differences");
        start += n;
    }
    for &v in &t.labels {
        match v {
            1 => pos += 1,
            0 => neg += 1,
            _ => ign += 1,
        }
    }
    println!("anchors: {pos} positive, {neg} negative, {ign} ignored (reference 8 / 76417 / 315)");
    ensure!((pos, neg, ign) == (8, 76417, 315));
    Ok(())
}

#[test]
fn roi_candidates_matching_sampling_and_mask_targets_are_exact() -> Result<()> {
    let fx = common::train::open_step_fixture()?;
    let cfg = train_rgbd_config();
    let gt = fx.gt()?;
    let proposals = Proposals {
        boxes: fx.boxes("rpn.proposals.boxes")?,
        objectness_logits: fx.f32("rpn.proposals.objectness_logits")?,
    };
    let labeler = RoiLabeler::new(&cfg.roi_heads)?;
    let cand = labeler.candidates(&proposals, &gt.boxes);
    ensure!(cand.boxes == fx.boxes("roi.candidates.boxes")?, "candidate boxes differ");
    let ref_logits = fx.f32("roi.candidates.objectness_logits")?;
    ensure!(
        cand.objectness_logits.iter().zip(&ref_logits).all(|(a, b)| a.to_bits() == b.to_bits()),
        "candidate logits differ (GT logit {} vs {})",
        cand.objectness_logits[1000],
        ref_logits[1000]
    );
    let (m, s) = labeler.label_and_sample(&cand, &gt.boxes, &gt.classes, &mut Shuffle::Identity);
    let d_labels = count_diff(&m.labels, &fx.i8("roi.candidates.labels")?);
    let ref_matched: Vec<usize> = fx.i64("roi.candidates.matched_gt_index")?.iter().map(|&v| v as usize).collect();
    let d_matched = count_diff(&m.matched_idx, &ref_matched);
    let ref_iou = fx.f32("roi.candidates.max_iou")?;
    let iou_diff = m.max_quality.iter().zip(&ref_iou).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    println!("roi.candidates: {d_labels} label diffs, {d_matched} matched diffs, max |Δ iou| {iou_diff:e}");
    ensure!(d_labels == 0 && d_matched == 0 && iou_diff == 0.0);

    let ref_order: Vec<usize> = fx.i64("roi.sampled.candidate_index")?.iter().map(|&v| v as usize).collect();
    ensure!(s.candidate_index == ref_order, "sampled order differs");
    ensure!(s.boxes == fx.boxes("roi.sampled.boxes")?, "sampled boxes differ");
    ensure!(s.gt_classes == fx.i64("roi.sampled.gt_classes")?, "sampled classes differ");
    ensure!(s.gt_boxes == fx.boxes("roi.sampled.gt_boxes")?, "sampled GT boxes differ");
    let sm: Vec<i64> = s.matched_gt.iter().map(|m| m.unwrap_or(0) as i64).collect();
    ensure!(sm == fx.i64("roi.sampled.matched_gt_index")?, "sampled matched GT differs");
    let fg = s.foreground();
    let ref_fg: Vec<usize> = fx.i64("roi.fg.index")?.iter().map(|&v| v as usize).collect();
    ensure!(fg == ref_fg, "foreground rows {fg:?} vs {ref_fg:?}");
    let fg_boxes: Vec<[f32; 4]> = fg.iter().map(|&i| s.boxes[i]).collect();
    ensure!(fg_boxes == fx.boxes("roi.fg.boxes")?, "fg boxes differ");
    println!("roi.sampled: {} ROIs, {} fg — order, boxes, classes, GT boxes identical", s.len(), fg.len());

    // mask targets and occlusion targets
    for (name, masks) in [("visible", &gt.visible_masks), ("amodal", &gt.amodal_masks)] {
        let reference = fx.u8(&format!("roi.fg.{name}_mask_targets"))?;
        let mut ours = Vec::new();
        for &i in &fg {
            let g = s.matched_gt[i].unwrap();
            ours.extend(crop_and_resize(&masks[g], gt.height, gt.width, s.boxes[i], 28));
        }
        let d = count_diff(&ours, &reference);
        println!("roi.fg.{name}_mask_targets: {} pixels, {d} differ", ours.len());
        ensure!(d == 0, "{name} mask targets: {d} pixels differ");
    }
    let occluded = gt.occluded();
    let rate: Vec<f32> = fg.iter().map(|&i| gt.occluded_rate[s.matched_gt[i].unwrap()]).collect();
    let target: Vec<i64> = fg.iter().map(|&i| occluded[s.matched_gt[i].unwrap()] as i64).collect();
    ensure!(rate == fx.f32("roi.fg.occluded_rate")?, "fg occluded rate differs");
    ensure!(target == fx.i64("roi.fg.occlusion_target")?, "occlusion targets differ");
    Ok(())
}
