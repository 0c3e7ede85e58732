//! Shared helpers of the training tests around the `train_rgbd` golden step.
#![allow(dead_code)]

use anyhow::Result;
pub use uoais_dev::parity::step_fixture::StepFixture;
use uoais_dev::fixture::test_fixture_dir;

pub const LEVELS: [&str; 5] = ["p2", "p3", "p4", "p5", "p6"];

/// The repository's `train_rgbd` step fixture.
pub fn open_step_fixture() -> Result<StepFixture> {
    StepFixture::open(&test_fixture_dir("train_rgbd"))
}

/// The train_rgbd config, as the fixture's `config.yaml` states it.
pub fn train_rgbd_config() -> uoais::config::UoaisConfig {
    open_step_fixture().and_then(|f| f.config()).expect("tests/fixtures/train_rgbd/config.yaml")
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
    let cfg = fx.config()?;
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
