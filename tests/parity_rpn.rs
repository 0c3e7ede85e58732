//! Stage-fed parity of the RPN against the golden fixtures (tiny_rgbd, tiny_depth):
//! anchors, head outputs, decoded boxes, proposal selection, and the whole RPN from `fpn.*`.
//!
//! Run with `cargo test --release --test parity_rpn -- --nocapture` to see the max diffs.

use anyhow::{ensure, Context, Result};
use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use std::collections::HashMap;
use std::time::Instant;
use uoais::config::{presets, UoaisConfig};
use uoais::modeling::anchor_generator::DefaultAnchorGenerator;
use uoais::modeling::box_regression::{boxes_from_tensor, boxes_to_tensor, Box2BoxTransform};
use uoais::structures::boxes::pairwise_iou;
use uoais::modeling::proposal_generator::find_top_proposals::decode_proposals;
use uoais::modeling::proposal_generator::layout::{
    deltas_of_image, flatten_anchor_deltas, flatten_objectness_logits, logits_of_image,
};
use uoais::modeling::proposal_generator::rpn::{find_top_rpn_proposals, Proposals, Rpn};
use uoais::modeling::proposal_generator::rpn_head::StandardRpnHead;
use uoais_dev::fixture::{compare, test_fixture_dir, Fixture, REL_TOL};
use uoais::util::trace::Trace;

const LEVELS: [&str; 5] = ["p2", "p3", "p4", "p5", "p6"];
/// Logits closer than this count as tied: their proposals may appear in either order
/// (golden/README.md "Discrete stages and ties").
const TIE_WINDOW: f32 = 1e-4;

struct Case {
    fx: Fixture,
    cfg: UoaisConfig,
    image_size: (usize, usize),
}

fn open(name: &str) -> Result<Case> {
    let fx = Fixture::open(&test_fixture_dir(name))?;
    let cfg = presets::by_name(name).with_context(|| format!("no preset named {name}"))?;
    let p2 = fx.get("fpn.p2")?;
    // The fixtures' input is unpadded 480×640, i.e. 4× the p2 grid.
    let (_, _, h, w) = p2.dims4()?;
    Ok(Case { fx, cfg, image_size: (h * 4, w * 4) })
}

/// `proposal_generator.*` of the fixture checkpoint, scoped at `proposal_generator`.
fn proposal_generator_vb(fx: &Fixture) -> Result<VarBuilder<'static>> {
    let path = fx.path("model_final.pth");
    let tensors = candle_core::pickle::read_all_with_key(&path, Some("model"))
        .with_context(|| format!("cannot read checkpoint {}", path.display()))?;
    let map: HashMap<String, Tensor> =
        tensors.into_iter().filter(|(k, _)| k.starts_with("proposal_generator.")).collect();
    ensure!(!map.is_empty(), "{}: no proposal_generator.* weights", path.display());
    Ok(VarBuilder::from_tensors(map, DType::F32, &Device::Cpu).pp("proposal_generator"))
}

fn features(fx: &Fixture) -> Result<Vec<Tensor>> {
    LEVELS.iter().map(|l| Ok(fx.get(&format!("fpn.{l}"))?.clone())).collect()
}

fn check(name: &str, ours: &Tensor, reference: &Tensor, rel_tol: f64) -> Result<()> {
    let c = compare(name, ours, reference, rel_tol)?;
    println!("{c}");
    ensure!(c.ok(), "{c}");
    Ok(())
}

struct RefOutputs {
    anchors: Vec<Vec<[f32; 4]>>,
    logits: Vec<Vec<f32>>,
    deltas: Vec<Vec<[f32; 4]>>,
}

fn reference_outputs(fx: &Fixture) -> Result<RefOutputs> {
    let mut r = RefOutputs { anchors: vec![], logits: vec![], deltas: vec![] };
    for l in LEVELS {
        r.anchors.push(boxes_from_tensor(fx.get(&format!("rpn.anchors.{l}"))?)?);
        r.logits.push(logits_of_image(&flatten_objectness_logits(fx.get(&format!("rpn.objectness_logits.{l}"))?)?, 0)?);
        r.deltas.push(deltas_of_image(&flatten_anchor_deltas(fx.get(&format!("rpn.anchor_deltas.{l}"))?, 4)?, 0)?);
    }
    Ok(r)
}

fn level_sizes(fx: &Fixture) -> Result<Vec<(usize, usize)>> {
    LEVELS.iter().map(|l| Ok(fx.get(&format!("fpn.{l}"))?.dims4().map(|(_, _, h, w)| (h, w))?)).collect()
}

// (a) anchors
fn anchors_match(name: &str) -> Result<()> {
    let case = open(name)?;
    let gen = DefaultAnchorGenerator::new(&case.cfg.anchors, &[4, 8, 16, 32, 64])?;
    let ours = gen.grid_anchors(&level_sizes(&case.fx)?);
    for (l, a) in LEVELS.iter().zip(&ours) {
        let reference = case.fx.get(&format!("rpn.anchors.{l}"))?;
        let c = compare(&format!("rpn.anchors.{l}"), &boxes_to_tensor(a, &Device::Cpu)?, reference, 0.0)?;
        println!("{c}");
        ensure!(c.max_abs_diff <= 1e-6, "{c}");
    }
    Ok(())
}

// (b) RPN head from the reference FPN features
fn head_matches(name: &str) -> Result<()> {
    let case = open(name)?;
    let vb = proposal_generator_vb(&case.fx)?;
    let head = StandardRpnHead::load(vb.pp("rpn_head"), case.cfg.backbone.fpn_out_channels, 3, 4, case.cfg.conv)?;
    let t = Instant::now();
    let (logits, deltas) = head.forward(&features(&case.fx)?)?;
    println!(
        "{name}: RPN head on p2..p6 (C={}) {:.1} ms",
        case.cfg.backbone.fpn_out_channels,
        t.elapsed().as_secs_f64() * 1e3
    );
    for (i, l) in LEVELS.iter().enumerate() {
        let n = format!("rpn.objectness_logits.{l}");
        check(&n, &logits[i], case.fx.get(&n)?, REL_TOL)?;
        let n = format!("rpn.anchor_deltas.{l}");
        check(&n, &deltas[i], case.fx.get(&n)?, REL_TOL)?;
    }
    Ok(())
}

// (c) decoding from the reference deltas and anchors
fn decoding_matches(name: &str) -> Result<()> {
    let case = open(name)?;
    let r = reference_outputs(&case.fx)?;
    let decoded = decode_proposals(&Box2BoxTransform::new(case.cfg.rpn.bbox_reg_weights), &r.anchors, &r.deltas);
    for (l, d) in LEVELS.iter().zip(&decoded) {
        let n = format!("rpn.decoded_boxes.{l}");
        check(&n, &boxes_to_tensor(d, &Device::Cpu)?, case.fx.get(&n)?, REL_TOL)?;
    }
    Ok(())
}

/// One-to-one match of reference proposal rows to ours, allowing any order among logits within
/// `window` of each other; a pair matches when its boxes agree to `box_tol` px. Returns, per
/// reference row, our matching row.
fn match_rows(
    ours: &Proposals,
    ref_boxes: &[[f32; 4]],
    ref_logits: &[f32],
    window: f32,
    box_tol: f32,
) -> Vec<Option<usize>> {
    let mut used = vec![false; ours.len()];
    ref_boxes
        .iter()
        .zip(ref_logits)
        .map(|(rb, &rl)| {
            let best = (0..ours.len())
                .filter(|&i| !used[i] && (ours.objectness_logits[i] - rl).abs() <= window)
                .map(|i| (i, (0..4).map(|k| (ours.boxes[i][k] - rb[k]).abs()).fold(0.0f32, f32::max)))
                .filter(|&(_, d)| d <= box_tol)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            best.map(|(i, _)| {
                used[i] = true;
                i
            })
        })
        .collect()
}

// (d) proposals from the reference logits / deltas
fn proposals_from_reference_outputs(name: &str) -> Result<()> {
    let case = open(name)?;
    let r = reference_outputs(&case.fx)?;
    let rpn = &case.cfg.rpn;
    let select = || {
        find_top_rpn_proposals(
            &r.anchors,
            &r.logits,
            &r.deltas,
            case.image_size,
            rpn.pre_nms_topk_test,
            rpn.post_nms_topk_test,
            rpn.nms_thresh,
            rpn.min_size,
        )
    };
    let mut times = Vec::new();
    let mut ours = select();
    for _ in 0..5 {
        let t = Instant::now();
        ours = select();
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    let anchors: usize = r.anchors.iter().map(Vec::len).sum();
    println!(
        "{name}: find_top_rpn_proposals on {anchors} anchors, {}x{} image: median {:.2} ms (min {:.2}), 1 thread",
        case.image_size.1, case.image_size.0, times[2], times[0]
    );

    let ref_boxes = boxes_from_tensor(case.fx.get("rpn.proposals.boxes")?)?;
    let ref_logits: Vec<f32> = case.fx.get("rpn.proposals.objectness_logits")?.to_vec1()?;
    println!("{name}: {} proposals (reference {})", ours.len(), ref_boxes.len());
    ensure!(ours.len() == ref_boxes.len(), "{} proposals, reference has {}", ours.len(), ref_boxes.len());
    ensure!(ours.objectness_logits.windows(2).all(|w| w[0] >= w[1]), "proposals not sorted by logit");

    // Both lists are sorted by logit, so the logits compare position by position whatever the
    // order among ties.
    let n = ours.len();
    let (_, our_logits_t) = ours.to_tensors(&Device::Cpu)?;
    check("rpn.proposals.objectness_logits", &our_logits_t, case.fx.get("rpn.proposals.objectness_logits")?, REL_TOL)?;
    let box_tol = (REL_TOL * 640.0) as f32;
    let matched = match_rows(&ours, &ref_boxes, &ref_logits, TIE_WINDOW, box_tol);
    let missing = matched.iter().filter(|m| m.is_none()).count();
    let moved = matched.iter().enumerate().filter(|(j, m)| **m != Some(*j)).count();
    println!("{name}: {} of {n} rows matched (boxes within {box_tol:.3} px, logits within {TIE_WINDOW:e}); {moved} at another position", n - missing);
    ensure!(missing == 0, "{missing} reference proposals have no counterpart");
    let aligned: Vec<[f32; 4]> = matched.iter().map(|m| m.map_or([f32::NAN; 4], |i| ours.boxes[i])).collect();
    check(
        "rpn.proposals.boxes (tie-aligned)",
        &boxes_to_tensor(&aligned, &Device::Cpu)?,
        case.fx.get("rpn.proposals.boxes")?,
        REL_TOL,
    )?;
    Ok(())
}

// (e) the whole RPN from the reference FPN features, with its trace
fn whole_rpn_from_fpn(name: &str) -> Result<()> {
    let case = open(name)?;
    let rpn = Rpn::load(&case.cfg, proposal_generator_vb(&case.fx)?)?;
    let mut trace = Trace::on();
    let t = Instant::now();
    let ours = rpn.forward_test(&features(&case.fx)?, case.image_size, &mut trace)?;
    println!("{name}: whole RPN (head + anchors + selection, trace on) {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
    for l in LEVELS {
        for stage in ["objectness_logits", "anchor_deltas", "anchors", "decoded_boxes"] {
            let n = format!("rpn.{stage}.{l}");
            let got = trace.get(&n).with_context(|| format!("trace lacks {n}"))?;
            check(&n, got, case.fx.get(&n)?, REL_TOL)?;
        }
    }
    for n in ["rpn.proposals.boxes", "rpn.proposals.objectness_logits"] {
        let got = trace.get(n).with_context(|| format!("trace lacks {n}"))?;
        ensure!(got.dims()[0] == ours.len(), "{n}: {} rows traced, {} proposals", got.dims()[0], ours.len());
    }

    let ref_boxes = boxes_from_tensor(case.fx.get("rpn.proposals.boxes")?)?;
    let ref_logits: Vec<f32> = case.fx.get("rpn.proposals.objectness_logits")?.to_vec1()?;
    // Greedy one-to-one match by IoU > 0.99, best IoU first.
    let iou = pairwise_iou(&ref_boxes, &ours.boxes);
    let mut pairs: Vec<(f32, usize, usize)> = Vec::new();
    for (j, row) in iou.iter().enumerate() {
        for (i, &v) in row.iter().enumerate() {
            if v > 0.99 {
                pairs.push((v, j, i));
            }
        }
    }
    pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (mut ref_used, mut our_used) = (vec![false; ref_boxes.len()], vec![false; ours.len()]);
    let (mut max_logit_diff, mut max_box_diff) = (0.0f32, 0.0f32);
    let mut matched = 0;
    for (_, j, i) in pairs {
        if !ref_used[j] && !our_used[i] {
            ref_used[j] = true;
            our_used[i] = true;
            matched += 1;
            max_logit_diff = max_logit_diff.max((ours.objectness_logits[i] - ref_logits[j]).abs());
            let d = ours.boxes[i].iter().zip(&ref_boxes[j]).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            max_box_diff = max_box_diff.max(d);
        }
    }
    println!(
        "{name}: whole RPN: {} proposals (reference {}), {matched} matched by IoU > 0.99; matched pairs: max logit diff {max_logit_diff:.2e}, max box diff {max_box_diff:.2e} px",
        ours.len(),
        ref_boxes.len()
    );
    ensure!(ours.len() == ref_boxes.len(), "{} proposals, reference has {}", ours.len(), ref_boxes.len());
    // Head logits differ from the reference by ~1e-5, so the per-level top-k cut and NMS at 0.7
    // may flip a few near-tied candidates; the reference itself reorders near-ties.
    ensure!(matched * 100 >= ref_boxes.len() * 99, "only {matched} of {} proposals matched", ref_boxes.len());
    let logit_tol = REL_TOL as f32 * ref_logits.iter().fold(1.0f32, |m, v| m.max(v.abs()));
    ensure!(max_logit_diff <= logit_tol, "matched proposals' logits differ by {max_logit_diff} > {logit_tol}");
    let box_tol = REL_TOL as f32 * 640.0;
    ensure!(max_box_diff <= box_tol, "matched proposals' boxes differ by {max_box_diff} px > {box_tol}");
    Ok(())
}

#[test]
fn rpn_rejects_bad_input() -> Result<()> {
    let case = open("tiny_depth")?;
    let rpn = Rpn::load(&case.cfg, proposal_generator_vb(&case.fx)?)?;
    let feats = features(&case.fx)?;
    let mut trace = Trace::off();
    assert!(rpn.forward_test(&feats[..4], case.image_size, &mut trace).is_err(), "4 levels accepted");
    let two: Vec<Tensor> = feats.iter().map(|f| Tensor::cat(&[f, f], 0)).collect::<candle_core::Result<_>>()?;
    assert!(rpn.forward_test(&two, case.image_size, &mut trace).is_err(), "batch of 2 accepted");
    let narrow: Vec<Tensor> = feats.iter().map(|f| f.narrow(1, 0, 16)).collect::<candle_core::Result<_>>()?;
    assert!(rpn.forward_test(&narrow, case.image_size, &mut trace).is_err(), "16-channel features accepted");
    let mut cfg = case.cfg.clone();
    cfg.rpn.in_features = vec!["res4".into()];
    assert!(Rpn::load(&cfg, proposal_generator_vb(&case.fx)?).is_err(), "non-FPN feature name accepted");
    Ok(())
}

macro_rules! per_fixture {
    ($($test:ident => $f:ident($name:literal);)*) => {
        $(#[test]
        fn $test() -> Result<()> {
            $f($name)
        })*
    };
}

per_fixture! {
    anchors_tiny_rgbd => anchors_match("tiny_rgbd");
    anchors_tiny_depth => anchors_match("tiny_depth");
    head_tiny_rgbd => head_matches("tiny_rgbd");
    head_tiny_depth => head_matches("tiny_depth");
    decoding_tiny_rgbd => decoding_matches("tiny_rgbd");
    decoding_tiny_depth => decoding_matches("tiny_depth");
    proposals_from_reference_tiny_rgbd => proposals_from_reference_outputs("tiny_rgbd");
    proposals_from_reference_tiny_depth => proposals_from_reference_outputs("tiny_depth");
    whole_rpn_tiny_rgbd => whole_rpn_from_fpn("tiny_rgbd");
    whole_rpn_tiny_depth => whole_rpn_from_fpn("tiny_depth");
}
