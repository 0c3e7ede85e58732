//! Post-processing parity: the reference's own mask probabilities and detection boxes pasted by
//! our detector_postprocess stages must give the reference's final masks, boxes, scores and
//! occlusion labels.

use anyhow::{Context, Result};
use candle_core::Tensor;
use uoais::postprocess::{postprocess, AmodalInstances, BitMask, RawDetections};
use uoais_dev::fixture::{test_fixture_dir, Fixture};

const NET_HW: (usize, usize) = (480, 640);

fn rows<const N: usize>(t: &Tensor) -> Result<Vec<[f32; N]>> {
    t.to_vec2::<f32>()?
        .into_iter()
        .map(|r| r.try_into().map_err(|_| anyhow::anyhow!("row is not {N} wide")))
        .collect()
}

fn raw_from_fixture(fx: &Fixture) -> Result<RawDetections> {
    let flat = |n: &str| -> Result<Vec<f32>> { Ok(fx.get(n)?.flatten_all()?.to_vec1::<f32>()?) };
    Ok(RawDetections {
        image_size: NET_HW,
        boxes: rows::<4>(fx.get("det.boxes")?)?,
        scores: flat("det.scores")?,
        classes: fx.get("det.classes")?.to_vec1::<i64>()?,
        mask_size: 28,
        visible_probs: flat("mask.visible.probs")?,
        amodal_probs: flat("mask.amodal.probs")?,
        occlusion_probs: Some(rows::<2>(fx.get("mask.occlusion.probs")?)?),
    })
}

fn reference_masks(fx: &Fixture, name: &str) -> Result<Vec<BitMask>> {
    let t = fx.get(name)?;
    let (n, h, wb) = t.dims3()?;
    let bytes = t.flatten_all()?.to_vec1::<u8>()?;
    (0..n)
        .map(|i| BitMask::from_packbits(&bytes[i * h * wb..(i + 1) * h * wb], h, NET_HW.1).context(name.to_string()))
        .collect()
}

fn check_fixture(name: &str) -> Result<()> {
    let fx = Fixture::open(&test_fixture_dir(name))?;
    let inst = postprocess(&raw_from_fixture(&fx)?, NET_HW)?;
    println!("== {name}: {} instances", inst.len());
    assert_eq!(inst.image_size, NET_HW);

    let ref_boxes = rows::<4>(fx.get("final.boxes")?)?;
    assert_eq!(inst.boxes, ref_boxes, "final boxes");
    assert_eq!(inst.scores, fx.get("final.scores")?.to_vec1::<f32>()?, "final scores");
    assert_eq!(inst.classes, fx.get("final.classes")?.to_vec1::<i64>()?, "final classes");
    let labels: Vec<i64> = inst.occluded.iter().map(|&o| i64::from(o)).collect();
    assert_eq!(labels, fx.get("final.occlusion_labels")?.to_vec1::<i64>()?, "occlusion labels");
    let ref_occ_scores = fx.get("final.occlusion_scores")?.to_vec1::<f32>()?;
    for (a, b) in inst.occlusion_scores.iter().zip(&ref_occ_scores) {
        assert!((a - b).abs() <= 1e-6, "occlusion score {a} vs {b}");
    }

    for (kind, ours) in
        [("amodal", &inst.amodal_masks), ("visible", &inst.visible_masks), ("occluded", &inst.invisible_masks)]
    {
        let reference = reference_masks(&fx, &format!("final.{kind}_masks_packbits"))?;
        assert_eq!(ours.len(), reference.len());
        let mut total_diff = 0;
        let mut worst: f64 = 1.0;
        for (i, (a, b)) in ours.iter().zip(&reference).enumerate() {
            let diff = a.xor(b)?.count();
            let iou = a.iou(b)?;
            total_diff += diff;
            worst = worst.min(iou);
            assert!(iou >= 0.995, "{name} {kind} mask {i}: IoU {iou:.5} ({diff} pixels differ)");
        }
        println!("{kind:>9} masks: {total_diff} pixels differ in all, worst IoU {worst:.5}");
    }
    Ok(())
}

#[test]
fn postprocess_parity_tiny_rgbd() -> Result<()> {
    check_fixture("tiny_rgbd")
}

#[test]
fn postprocess_parity_tiny_depth() -> Result<()> {
    check_fixture("tiny_depth")
}

fn upsample2(m: &BitMask) -> BitMask {
    let mut out = BitMask::new(2 * m.height(), 2 * m.width());
    for y in 0..out.height() {
        for x in 0..out.width() {
            if m.get(y / 2, x / 2) {
                out.set(y, x, true);
            }
        }
    }
    out
}

#[test]
fn output_size_other_than_network_size_scales_boxes_and_masks() -> Result<()> {
    let fx = Fixture::open(&test_fixture_dir("tiny_rgbd"))?;
    let raw = raw_from_fixture(&fx)?;
    let net = postprocess(&raw, NET_HW)?;
    let big = postprocess(&raw, (960, 1280))?;
    assert_eq!(big.image_size, (960, 1280));
    assert_eq!(big.len(), net.len());
    for (b, n) in big.boxes.iter().zip(&net.boxes) {
        for k in 0..4 {
            assert_eq!(b[k], n[k] * 2.0);
        }
    }
    // The tiny model's masks are speckled, so compare areas rather than shapes here.
    let (a_big, a_net): (u64, u64) =
        big.amodal_masks.iter().zip(&net.amodal_masks).fold((0, 0), |(x, y), (b, n)| (x + b.count(), y + n.count()));
    let ratio = a_big as f64 / (4 * a_net) as f64;
    println!("amodal area at 1280x960 / (4 x area at 640x480) = {ratio:.4}");
    assert!((0.95..1.05).contains(&ratio), "area ratio {ratio}");

    // A smooth (disk-shaped) probability map pasted at 2x matches the upsampled 1x paste.
    let m = 28;
    let disk: Vec<f32> = (0..m * m)
        .map(|i| {
            let (y, x) = ((i / m) as f32 - 13.5, (i % m) as f32 - 13.5);
            (1.0 - (x * x + y * y).sqrt() / 14.0).clamp(0.0, 1.0)
        })
        .collect();
    let raw = RawDetections {
        image_size: (100, 120),
        boxes: vec![[20.3, 10.7, 80.2, 70.1]],
        scores: vec![0.9],
        classes: vec![0],
        mask_size: m,
        visible_probs: disk.clone(),
        amodal_probs: disk,
        occlusion_probs: Some(vec![[0.9, 0.1]]),
    };
    let small = postprocess(&raw, (100, 120))?;
    let large = postprocess(&raw, (200, 240))?;
    let iou = large.amodal_masks[0].iou(&upsample2(&small.amodal_masks[0]))?;
    println!("disk: IoU {iou:.4} between the 2x paste and the upsampled 1x paste");
    assert!(iou > 0.95, "disk IoU {iou}");
    Ok(())
}

#[test]
fn empty_boxes_are_dropped_consistently() -> Result<()> {
    let m = 28;
    let raw = RawDetections {
        image_size: (100, 100),
        // second box collapses to zero width after clipping
        boxes: vec![[10.0, 10.0, 40.0, 50.0], [120.0, 10.0, 150.0, 20.0], [50.0, 50.0, 90.0, 95.0]],
        scores: vec![0.9, 0.8, 0.7],
        classes: vec![0; 3],
        mask_size: m,
        visible_probs: [vec![0.9; m * m], vec![0.9; m * m], vec![0.2; m * m]].concat(),
        amodal_probs: vec![0.9; 3 * m * m],
        occlusion_probs: Some(vec![[0.2, 0.8], [0.5, 0.5], [0.6, 0.4]]),
    };
    let inst = postprocess(&raw, (100, 100))?;
    assert_eq!(inst.len(), 2);
    assert_eq!(inst.scores, vec![0.9, 0.7]);
    assert_eq!(inst.occluded, vec![true, false]);
    assert_eq!(inst.occlusion_scores, vec![0.8, 0.6]);
    // instance 0: visible == amodal → empty invisible; instance 1 not occluded → zeroed.
    assert!(inst.invisible_masks.iter().all(BitMask::is_empty));
    assert!(inst.visible_masks[1].is_empty() && !inst.amodal_masks[1].is_empty());

    // Without an occlusion head: the area rule decides and the XOR masks are kept.
    let raw2 = RawDetections { occlusion_probs: None, ..raw };
    let inst = postprocess(&raw2, (100, 100))?;
    assert_eq!(inst.occluded, vec![false, true]);
    assert_eq!(inst.invisible_masks[1], inst.amodal_masks[1]);

    // No detections at all.
    let none = RawDetections {
        boxes: vec![],
        scores: vec![],
        classes: vec![],
        visible_probs: vec![],
        amodal_probs: vec![],
        occlusion_probs: Some(vec![]),
        ..raw2
    };
    let inst: AmodalInstances = postprocess(&none, (100, 100))?;
    assert!(inst.is_empty() && inst.image_size == (100, 100));

    // Inconsistent input is an error, not a panic.
    let bad = RawDetections { scores: vec![0.5], ..raw_from_fixture(&Fixture::open(&test_fixture_dir("tiny_depth"))?)? };
    assert!(postprocess(&bad, NET_HW).is_err());
    assert!(postprocess(&none, (0, 100)).is_err());
    Ok(())
}

#[test]
fn raw_detections_from_model_tensors() -> Result<()> {
    use uoais::modeling::roi_heads::hom::HomOutput;
    let fx = Fixture::open(&test_fixture_dir("tiny_depth"))?;
    let hom = HomOutput {
        visible_logits: fx.get("mask.visible.logits")?.clone(),
        amodal_logits: fx.get("mask.amodal.logits")?.clone(),
        occlusion_logits: Some(fx.get("mask.occlusion.logits")?.clone()),
        visible_probs: fx.get("mask.visible.probs")?.clone(),
        amodal_probs: fx.get("mask.amodal.probs")?.clone(),
        occlusion_probs: Some(fx.get("mask.occlusion.probs")?.clone()),
    };
    let raw = RawDetections::from_tensors(NET_HW, fx.get("det.boxes")?, fx.get("det.scores")?, fx.get("det.classes")?, hom.probs())?;
    assert_eq!(raw, raw_from_fixture(&fx)?);
    let short = Tensor::zeros((3, 4), candle_core::DType::F32, &candle_core::Device::Cpu)?;
    assert!(RawDetections::from_tensors(NET_HW, &short, fx.get("det.scores")?, fx.get("det.classes")?, hom.probs()).is_err());
    Ok(())
}
