//! The model on odd inputs: malformed input tensors, tiny and odd image sizes, NaN inputs,
//! configs that do not fit the checkpoint and absurd config values give errors (or work), never
//! a panic or a NaN reaching the network.

use uoais_dev::fixture::test_fixture_dir;

mod common;
use common::mutants::*;

fn tiny_config() -> uoais::config::UoaisConfig {
    uoais::config::yaml::load_yaml(&test_fixture_dir("tiny_rgbd").join("config.yaml")).unwrap()
}

fn tiny_state() -> uoais::checkpoint::StateDict {
    uoais::checkpoint::load_state_dict(&tiny_checkpoint()).unwrap()
}

fn predictor(cfg: &uoais::config::UoaisConfig, state: &uoais::checkpoint::StateDict) -> anyhow::Result<uoais::predictor::Predictor> {
    uoais::predictor::Predictor::from_state_dict(cfg, state, &tiny_checkpoint(), &candle_core::Device::Cpu)
}

fn tiny_frame() -> (uoais::preprocess::RgbImage, uoais::preprocess::DepthImage) {
    let t = test_fixture_dir("tiny_rgbd");
    (uoais::preprocess::read_rgb(&t.join("rgb.png")).unwrap(), uoais::preprocess::read_depth(&t.join("depth.png"), uoais::preprocess::DepthScale::Auto).unwrap())
}

#[test]
fn model_rejects_malformed_input_tensors() {
    use candle_core::{DType, Device, Tensor};
    let p = predictor(&tiny_config(), &tiny_state()).unwrap();
    let net = p.net();
    let mut panics = Panics::default();
    let dev = Device::Cpu;
    let z = |dims: &[usize]| Tensor::zeros(dims, DType::F32, &dev).unwrap();
    let mut nan = vec![0f32; 6 * 64 * 64];
    nan[1234] = f32::NAN;
    let nan = Tensor::from_vec(nan, (1, 6, 64, 64), &dev).unwrap();
    let cases: Vec<(&str, Tensor, (usize, usize), &str)> = vec![
        ("5 channels", z(&[1, 5, 64, 64]), (64, 64), "channels"),
        ("3 channels for the RGB-D model", z(&[1, 3, 64, 64]), (64, 64), "channels"),
        ("batch of 2", z(&[2, 6, 64, 64]), (64, 64), "one image at a time"),
        ("3-d input", z(&[6, 64, 64]), (64, 64), "one image at a time"),
        ("0x0 input", z(&[1, 6, 0, 0]), (0, 0), "non-empty"),
        ("not padded to 32", z(&[1, 6, 50, 70]), (50, 70), "multiple of 32"),
        ("image larger than the padded input", z(&[1, 6, 32, 32]), (40, 40), "inside the padding"),
        ("a NaN pixel", nan, (64, 64), "NaN"),
    ];
    for (label, x, size, want) in cases {
        let r = panics.run(label, None, || match net.forward(&x, size, &mut uoais::util::trace::Trace::off()) {
            Ok(_) => Err(format!("accepted {:?}", x.dims())),
            Err(e) if format!("{e:#}").contains(want) => Ok(()),
            Err(e) => Err(format!("error does not say {want:?}: {e:#}")),
        });
        if r.is_none() {
            panics.cases.push(format!("{label}: not refused with a clear error"));
        }
    }
    // A zero input the size of one res5 cell runs (nothing to detect, but no failure).
    let r = panics.run("32x32 zeros", None, || net.forward(&z(&[1, 6, 32, 32]), (8, 8), &mut uoais::util::trace::Trace::off()));
    if let Some(out) = r {
        println!("32x32 zero input: {} proposals, {} detections", out.num_proposals, out.detections.len());
    }
    panics.finish("malformed input tensors");
}

#[test]
fn predictor_on_tiny_and_odd_image_sizes() {
    let state = tiny_state();
    let (rgb, depth) = tiny_frame();
    let mut panics = Panics::default();
    for (w, h) in [(8, 8), (1, 1), (31, 17)] {
        let mut cfg = tiny_config();
        (cfg.input.img_size, cfg.rpn.post_nms_topk_test, cfg.roi_heads.detections_per_image) = ((w, h), 100, 8);
        let label = format!("IMG_SIZE {w}x{h}");
        let Some(p) = panics.run(&label, None, || predictor(&cfg, &state)) else { continue };
        let started = std::time::Instant::now();
        if let Some(pred) = panics.run(&label, None, || p.predict(Some(&rgb), Some(&depth))) {
            let inst = &pred.instances;
            println!("{label}: {} instances from {} proposals in {:.2} s", inst.len(), pred.num_proposals, started.elapsed().as_secs_f64());
            let ok_box = |b: &[f32; 4]| b.iter().all(|v| v.is_finite()) && b[0] >= 0.0 && b[1] >= 0.0 && b[2] <= w as f32 && b[3] <= h as f32;
            if inst.image_size != (h, w) || !inst.boxes.iter().all(ok_box) || !inst.scores.iter().all(|s| (0.0..=1.0).contains(s)) {
                panics.cases.push(format!("{label}: results outside the image or not finite: {:?} {:?}", inst.boxes, inst.scores));
            }
            if inst.amodal_masks.iter().chain(&inst.visible_masks).any(|m| m.size() != (h, w)) {
                panics.cases.push(format!("{label}: a mask is not {h}x{w}"));
            }
        }
    }
    // Results mapped to another size: odd ones work, empty and absurd ones are refused.
    let mut cfg = tiny_config();
    cfg.input.img_size = (32, 24);
    let p = predictor(&cfg, &state).unwrap();
    let at = |hw| p.predict_at(Some(&rgb), Some(&depth), Some(hw), &mut uoais::util::trace::Trace::off(), &mut uoais::util::timing::StageTimer::disabled());
    match panics.run("output size 3x1000", None, || at((3, 1000))) {
        Some(pred) if pred.instances.amodal_masks.iter().all(|m| m.size() == (3, 1000)) => {}
        Some(_) => panics.cases.push("output size 3x1000: masks of another size".into()),
        None => panics.cases.push("output size 3x1000 refused".into()),
    }
    for hw in [(0, 5), (1 << 20, 1 << 20), (usize::MAX, 2)] {
        if panics.run(&format!("output size {hw:?}"), None, || at(hw)).is_some() {
            panics.cases.push(format!("output size {hw:?} was accepted"));
        }
    }
    cfg.input.img_size = (0, 0);
    if panics.run("IMG_SIZE 0x0", None, || predictor(&cfg, &state)).is_some() {
        panics.cases.push("IMG_SIZE 0x0 was accepted".into());
    }
    cfg.input.img_size = (1 << 40, 480);
    if panics.run("IMG_SIZE 2^40 x 480", None, || predictor(&cfg, &state)).is_some() {
        panics.cases.push("IMG_SIZE 2^40 x 480 was accepted".into());
    }
    panics.finish("odd image sizes");
}

#[test]
fn no_nan_reaches_the_network() {
    use uoais::preprocess::{prepare_with, read_depth_with, DepthOptions, DepthScale, InputSpec};
    let cfg = tiny_config();
    let spec = InputSpec::from_config(&cfg).unwrap();
    let (rgb, _) = tiny_frame();
    let (w, h) = (rgb.width, rgb.height);
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = Rng(19);
    // Depth with NaN, ±inf, negative, zero and huge values, read with NaN-as-invalid.
    let specials = [f32::NAN, f32::INFINITY, -f32::INFINITY, -5.0, 0.0, 1e30, f32::MAX, 1e-30];
    let values: Vec<f32> = (0..w * h).map(|_| if rng.below(3) == 0 { *rng.pick(&specials) } else { 250.0 + rng.below(2000) as f32 }).collect();
    let f = write(tmp.path(), "depth.npy", &uoais::preprocess::npy::write_npy_f32(&[h, w], &values));
    let e = uoais::preprocess::read_depth(&f, DepthScale::Auto).unwrap_err().to_string();
    assert!(e.contains("NaN") && e.contains("depth.npy"), "{e}");
    for scale in [DepthScale::Auto, DepthScale::Factor(1000.0), DepthScale::Factor(1e-30)] {
        let depth = match read_depth_with(&f, &DepthOptions { scale, non_finite_as_invalid: true, ..Default::default() }) {
            Ok(d) => d,
            Err(e) => {
                println!("{scale:?}: refused: {e}");
                continue;
            }
        };
        let x = prepare_with(Some(&rgb), Some(&depth), &spec).unwrap().to_tensor_with(&spec, &candle_core::Device::Cpu).unwrap();
        assert_eq!(uoais::checkpoint::count_non_finite(&x).unwrap(), 0, "{scale:?}: the network input holds non-finite values");
    }
    // Normalisation constants that would make the input non-finite are refused.
    for (mean, std) in [(f32::NAN, 1.0), (0.0, 1e-45), (f32::INFINITY, 1.0), (0.0, f32::NAN)] {
        let mut bad = cfg.clone();
        bad.input.pixel_mean[2] = mean;
        bad.input.pixel_std[2] = std;
        let e = InputSpec::from_config(&bad).map(|_| ()).unwrap_err().to_string();
        assert!(e.contains("PIXEL"), "mean {mean} std {std}: {e}");
    }
    // NaN weights are refused when the model is built, naming the tensor.
    let mut state = tiny_state();
    let name = "roi_heads.box_predictor.cls_score.weight";
    let t = &state[name];
    let mut v = t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    v[3] = f32::NAN;
    let nan = candle_core::Tensor::from_vec(v, t.dims(), &candle_core::Device::Cpu).unwrap();
    state.insert(name.to_string(), nan);
    let e = format!("{:#}", predictor(&cfg, &state).map(|_| ()).unwrap_err());
    assert!(e.contains(name) && e.contains("NaN") && e.contains("model_final.pth"), "{e}");
}

#[test]
fn config_that_does_not_fit_the_checkpoint() {
    let state = tiny_state();
    // The full-width RGB-D preset against the narrow tiny checkpoint: every conv is mis-shaped.
    let e = format!("{:#}", predictor(&uoais::config::presets::rgbd(), &state).map(|_| ()).unwrap_err());
    println!("{}", e.lines().take(6).collect::<Vec<_>>().join("\n"));
    assert!(e.contains("model_final.pth does not fit the model"), "{e}");
    assert!(e.contains("wrong shape") && e.contains("backbone.bottom_up_rgb.stem.conv1.weight: model [64, 3, 7, 7], checkpoint [16, 3, 7, 7]"), "{e}");
    // One width changed in the YAML.
    let mut cfg = tiny_config();
    cfg.backbone.resnet.res2_out_channels = 64;
    let e = format!("{:#}", predictor(&cfg, &state).map(|_| ()).unwrap_err());
    assert!(e.contains("backbone.bottom_up_rgb.res2.0.conv3.weight: model [64, 8, 1, 1], checkpoint [32, 8, 1, 1]"), "{e}");
    // The depth-only config against the RGB-D checkpoint: names missing and unexpected.
    let e = format!("{:#}", predictor(&uoais::config::presets::tiny_depth(), &state).map(|_| ()).unwrap_err());
    assert!(e.contains("missing") && e.contains("backbone.bottom_up.stem.conv1.weight") && e.contains("unexpected"), "{e}");
}

/// Config values of the right type but an absurd value: building the model and running it must
/// fail with an error (or work), never panic. Random weights, a 64×48 input for speed.
#[test]
fn absurd_config_values() {
    use uoais::checkpoint::{record_shapes, Fill};
    use uoais::config::UoaisConfig;
    use uoais::modeling::uoais_net::UoaisNet;
    type Tweak = fn(&mut UoaisConfig);
    // (what, must it be refused, the change)
    let tweaks: Vec<(&str, bool, Tweak)> = vec![
        ("no tweak", false, |_| {}),
        ("ANCHOR_GENERATOR.SIZES []", true, |c| c.anchors.sizes.clear()),
        ("ANCHOR_GENERATOR.SIZES [[]]*5", true, |c| c.anchors.sizes.iter_mut().for_each(Vec::clear)),
        ("ANCHOR_GENERATOR.SIZES [[0]]*5", true, |c| c.anchors.sizes.iter_mut().for_each(|s| *s = vec![0.0])),
        ("ANCHOR_GENERATOR.SIZES [[-32]]*5", true, |c| c.anchors.sizes.iter_mut().for_each(|s| *s = vec![-32.0])),
        ("ASPECT_RATIOS [[]]", true, |c| c.anchors.aspect_ratios = vec![vec![]]),
        ("ASPECT_RATIOS [[0]]", true, |c| c.anchors.aspect_ratios = vec![vec![0.0]]),
        ("ASPECT_RATIOS [[NaN]]", true, |c| c.anchors.aspect_ratios = vec![vec![f32::NAN]]),
        ("ANCHOR offset NaN", true, |c| c.anchors.offset = f32::NAN),
        ("RPN.IN_FEATURES []", true, |c| c.rpn.in_features.clear()),
        ("RPN.IN_FEATURES [p9]", true, |c| c.rpn.in_features = vec!["p9".into()]),
        ("ROI_HEADS.IN_FEATURES [p2]", true, |c| c.roi_heads.in_features = vec!["p2".into()]),
        ("ROI_HEADS.IN_FEATURES []", true, |c| c.roi_heads.in_features.clear()),
        ("RESNETS.OUT_FEATURES [res2]", true, |c| c.backbone.resnet.out_features = vec!["res2".into()]),
        ("RESNETS.OUT_FEATURES []", true, |c| c.backbone.resnet.out_features.clear()),
        ("RESNETS.DEPTH 18", true, |c| c.backbone.resnet.depth = 18),
        ("RESNETS.WIDTH_PER_GROUP 0", true, |c| c.backbone.resnet.width_per_group = 0),
        ("RESNETS.STEM_OUT_CHANNELS 0", true, |c| c.backbone.resnet.stem_out_channels = 0),
        ("FPN.OUT_CHANNELS 0", true, |c| (c.backbone.fpn_out_channels, c.box_head.conv_dim, c.mask_head.conv_dim) = (0, 0, 0)),
        ("BACKBONE.FREEZE_AT 9", true, |c| c.backbone.resnet.freeze_at = 9),
        ("PRE_NMS_TOPK_TEST 0", false, |c| c.rpn.pre_nms_topk_test = 0),
        ("POST_NMS_TOPK_TEST 0", false, |c| c.rpn.post_nms_topk_test = 0),
        ("RPN.NMS_THRESH NaN", true, |c| c.rpn.nms_thresh = f32::NAN),
        ("RPN.NMS_THRESH -1", true, |c| c.rpn.nms_thresh = -1.0),
        ("PROPOSAL_GENERATOR.MIN_SIZE NaN", true, |c| c.rpn.min_size = f32::NAN),
        ("RPN.BBOX_REG_WEIGHTS 0", true, |c| c.rpn.bbox_reg_weights = [0.0; 4]),
        ("ROI_HEADS.NUM_CLASSES 0", true, |c| c.roi_heads.num_classes = 0),
        ("ROI_HEADS.NUM_CLASSES 3", false, |c| c.roi_heads.num_classes = 3),
        ("SCORE_THRESH_TEST NaN", true, |c| c.roi_heads.score_thresh_test = f32::NAN),
        ("SCORE_THRESH_TEST 2", true, |c| c.roi_heads.score_thresh_test = 2.0),
        ("NMS_THRESH_TEST NaN", true, |c| c.roi_heads.nms_thresh_test = f32::NAN),
        ("DETECTIONS_PER_IMAGE 0", false, |c| c.roi_heads.detections_per_image = 0),
        ("ROI_BOX_HEAD.POOLER_RESOLUTION 0", true, |c| c.box_head.pooler_resolution = 0),
        ("ROI_BOX_HEAD.POOLER_RESOLUTION 1", false, |c| c.box_head.pooler_resolution = 1),
        ("ROI_BOX_HEAD.NUM_CONV 0", false, |c| c.box_head.num_conv = 0),
        ("ROI_BOX_HEAD.NUM_FC 2", false, |c| c.box_head.num_fc = 2),
        ("ROI_BOX_HEAD.POOLER_TYPE ROIPool", true, |c| c.box_head.pooler_type = "ROIPool".into()),
        ("ROI_BOX_HEAD.BBOX_REG_WEIGHTS 0", true, |c| c.box_head.bbox_reg_weights = [0.0; 4]),
        ("ROI_MASK_HEAD.POOLER_RESOLUTION 0", true, |c| c.mask_head.pooler_resolution = 0),
        ("ROI_MASK_HEAD.POOLER_RESOLUTION 1", false, |c| c.mask_head.pooler_resolution = 1),
        ("ROI_MASK_HEAD.POOLER_RESOLUTION 3", false, |c| c.mask_head.pooler_resolution = 3),
        ("ROI_MASK_HEAD.NUM_CONV 0", false, |c| c.mask_head.num_conv = 0),
        ("PREDICTION_ORDER []", false, |c| c.hom.prediction_order.clear()),
        ("PREDICTION_ORDER [V, V, V]", false, |c| c.hom.prediction_order = vec![uoais::config::HeadKind::Visible; 3]),
        ("GUIDANCE_TYPE add", false, |c| c.hom.guidance_type = "add".into()),
        ("GUIDANCE_TYPE xyz", true, |c| c.hom.guidance_type = "xyz".into()),
        ("no MLC, no HOM", false, |c| (c.hom.multi_level_coding, c.hom.hierarchical) = (false, false)),
        ("no occlusion head", false, |c| (c.hom.occ_cls_at_box, c.hom.occ_cls_at_mask) = (false, false)),
    ];
    let (rgb, depth) = tiny_frame();
    let mut p = Panics::default();
    for (label, must_refuse, tweak) in tweaks {
        let mut cfg = tiny_config();
        // Few proposals and detections keep random weights fast.
        (cfg.input.img_size, cfg.rpn.post_nms_topk_test, cfg.roi_heads.detections_per_image) = ((64, 48), 64, 5);
        tweak(&mut cfg);
        let started = std::time::Instant::now();
        let out = p.run(label, None, || -> anyhow::Result<_> {
            let (net, _) = record_shapes(&candle_core::Device::Cpu, Fill::Random { seed: 7 }, |vb| UoaisNet::load(&cfg, vb))?;
            uoais::predictor::Predictor::from_net(net, &candle_core::Device::Cpu)?.predict(Some(&rgb), Some(&depth))
        });
        println!("{label}: {} in {:.2} s", out.as_ref().map(|o| format!("{} instances", o.instances.len())).unwrap_or("error".into()), started.elapsed().as_secs_f64());
        if must_refuse && out.is_some() {
            p.cases.push(format!("{label}: accepted, but the model cannot mean it"));
        }
        if let Some(out) = out {
            let i = &out.instances;
            if !i.boxes.iter().flatten().chain(&i.scores).all(|v| v.is_finite()) {
                p.cases.push(format!("{label}: non-finite results {:?} {:?}", i.boxes, i.scores));
            }
        }
    }
    p.finish("absurd config values");
}
