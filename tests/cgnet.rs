//! CG-Net foreground segmentation parity (tests/fixtures/preprocess: seeded-random weights
//! cgnet_random.pth, cgnet.safetensors with scene0/scene1 input/logits/masks) and the instance
//! filter rules of spec §12.3.

use candle_core::{DType, Device, Module, Tensor};
use candle_nn::VarBuilder;
use std::collections::HashMap;
use std::path::Path;
use uoais::cgnet::{argmax_mask, cgnet_input, filter_instances, foreground_mask, keep_instance, CgNet, OverlapRule};
use uoais::preprocess::{prepare_with, read_depth, read_rgb, DepthScale, InputLayout, InputSpec, ModelInput};
use uoais_dev::fixture::{compare, test_fixture_dir, REL_TOL};

fn load_net() -> CgNet {
    let path = test_fixture_dir("preprocess").join("cgnet_random.pth");
    let tensors: HashMap<String, Tensor> = candle_core::pickle::read_all_with_key(&path, Some("model")).unwrap().into_iter().collect();
    assert_eq!(tensors.len(), 498, "state dict entries (spec §12.2)");
    CgNet::load(VarBuilder::from_tensors(tensors, DType::F32, &Device::Cpu)).unwrap()
}

fn references() -> HashMap<String, Tensor> {
    candle_core::safetensors::load(test_fixture_dir("preprocess").join("cgnet.safetensors"), &Device::Cpu).unwrap()
}

fn scene_input(rgb: &Path, depth: &Path) -> ModelInput {
    let spec = InputSpec::official(InputLayout::RgbD);
    let rgb = read_rgb(rgb).unwrap();
    let depth = read_depth(depth, DepthScale::Auto).unwrap();
    prepare_with(Some(&rgb), Some(&depth), &spec).unwrap()
}

fn scenes() -> Vec<(&'static str, ModelInput)> {
    let tiny = test_fixture_dir("tiny_rgbd");
    let pre = test_fixture_dir("preprocess");
    vec![
        ("scene0", scene_input(&tiny.join("rgb.png"), &tiny.join("depth.png"))),
        ("scene1", scene_input(&pre.join("cgnet_scene1_rgb.png"), &pre.join("depth0_mm.png"))),
    ]
}

fn max_abs(t: &Tensor) -> f32 {
    t.abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar::<f32>().unwrap()
}

/// Pixels where our mask differs from the reference must be near-ties of the reference logits
/// (|l1 − l0| within twice our logit error): anything else is a real disagreement.
fn check_mask_flips(name: &str, ours: &[u8], reference: &[u8], gap: &[f32], logit_err: f32, scale: usize, width: usize) -> usize {
    let mut flips = 0;
    for (k, (a, b)) in ours.iter().zip(reference).enumerate() {
        if a != b {
            flips += 1;
            let (y, x) = (k / width / scale, k % width / scale);
            let g = gap[y * (width / scale) + x];
            assert!(g <= 2.0 * logit_err, "{name}: pixel {k} flipped with reference logit gap {g} > 2·{logit_err}");
        }
    }
    println!("{name}: {flips} differing mask pixels (all at near-ties)");
    flips
}

#[test]
fn cgnet_matches_reference() {
    let net = load_net();
    let refs = references();
    for (name, input) in scenes() {
        // Input built from the files through our preprocessing.
        let x = cgnet_input(input.bgr.as_ref().unwrap(), input.depth.as_ref().unwrap(), &Device::Cpu).unwrap();
        let ref_x = &refs[&format!("{name}.input")];
        let dx = max_abs(&(&x - ref_x).unwrap());
        println!("{name}.input max|Δ| {dx:e}");
        assert_eq!(dx, 0.0, "{name}: CG-Net input must be exact");

        // Stage-fed logits.
        let t0 = std::time::Instant::now();
        let logits = net.forward(ref_x).unwrap();
        println!("{name} CG-Net forward {:.0} ms (CPU)", t0.elapsed().as_secs_f64() * 1e3);
        let ref_logits = &refs[&format!("{name}.logits")];
        let cmp = compare(&format!("{name}.logits"), &logits, ref_logits, REL_TOL).unwrap();
        println!("{cmp}");
        assert!(cmp.ok(), "{cmp}");

        // Masks: argmax at 320×240 and the 640×480 foreground mask from the whole pipeline.
        let l = ref_logits.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let (l0, l1) = l.split_at(240 * 320);
        let gap: Vec<f32> = l0.iter().zip(l1).map(|(a, b)| (a - b).abs()).collect();
        let err = cmp.max_abs_diff as f32;
        let small = argmax_mask(&logits).unwrap();
        let ref_small = refs[&format!("{name}.argmax_320x240")].flatten_all().unwrap().to_vec1::<u8>().unwrap();
        let f1 = check_mask_flips(&format!("{name}.argmax_320x240"), &small.data, &ref_small, &gap, err, 1, 320);
        let fg = foreground_mask(&net, &input, &Device::Cpu).unwrap();
        assert_eq!((fg.height, fg.width, fg.channels), (480, 640, 1));
        let ref_fg = refs[&format!("{name}.mask_640x480")].flatten_all().unwrap().to_vec1::<u8>().unwrap();
        let f2 = check_mask_flips(&format!("{name}.mask_640x480"), &fg.data, &ref_fg, &gap, err, 2, 640);
        assert!(f1 <= 8 && f2 <= 32, "{name}: more flips than the README's near-ties allow");
        let frac = fg.data.iter().filter(|&&v| v == 1).count() as f64 / fg.data.len() as f64;
        println!("{name} foreground fraction {frac:.3}");
    }
}

#[test]
fn instance_filter_rules() {
    let fg = [1u8, 1, 0, 0];
    // Overlap exactly 0.5 is kept by both rules.
    assert!(keep_instance(&[1, 0, 1, 0], &fg, OverlapRule::RemoveBelowHalf));
    assert!(keep_instance(&[1, 0, 1, 0], &fg, OverlapRule::KeepAtLeastHalf));
    // 1/3 < 0.5 is removed by both.
    assert!(!keep_instance(&[1, 0, 1, 1], &fg, OverlapRule::RemoveBelowHalf));
    assert!(!keep_instance(&[1, 0, 1, 1], &fg, OverlapRule::KeepAtLeastHalf));
    // An empty mask: NaN < 0.5 is false in the demos (kept), NaN >= 0.5 false in eval (dropped).
    assert!(keep_instance(&[0, 0, 0, 0], &fg, OverlapRule::RemoveBelowHalf));
    assert!(!keep_instance(&[0, 0, 0, 0], &fg, OverlapRule::KeepAtLeastHalf));
    let masks = vec![vec![1u8, 1, 0, 0], vec![0, 0, 1, 1], vec![0, 0, 0, 0], vec![0, 1, 1, 0]];
    assert_eq!(filter_instances(&masks, &fg, OverlapRule::RemoveBelowHalf).unwrap(), vec![0, 2, 3]);
    assert_eq!(filter_instances(&masks, &fg, OverlapRule::KeepAtLeastHalf).unwrap(), vec![0, 3]);
    assert!(filter_instances(&[vec![1u8; 3]], &fg, OverlapRule::KeepAtLeastHalf).is_err());
}
