//! YAML config loading: the fixtures' complete `cfg.dump()` files, official-style configs with
//! `_BASE_`, and the error paths (malformed YAML, wrong types, unsupported values).

use std::path::{Path, PathBuf};
use uoais::config::presets;
use uoais::config::yaml::{load_yaml, resolve_config};
use uoais::config::UoaisConfig;
use uoais_dev::fixture::test_fixture_dir;

fn with_weights(mut c: UoaisConfig, w: &str) -> UoaisConfig {
    c.weights = w.to_string();
    c
}

fn configs_dir() -> PathBuf {
    test_fixture_dir("configs")
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn err_text(r: anyhow::Result<UoaisConfig>) -> String {
    format!("{:#}", r.expect_err("expected an error"))
}

#[test]
fn tiny_rgbd_dump_is_the_tiny_preset() {
    let c = load_yaml(&test_fixture_dir("tiny_rgbd").join("config.yaml")).unwrap();
    assert_eq!(c, with_weights(presets::tiny_rgbd(), "model_final.pth"));
}

#[test]
fn tiny_depth_dump_is_the_tiny_preset() {
    let c = load_yaml(&test_fixture_dir("tiny_depth").join("config.yaml")).unwrap();
    assert_eq!(c, with_weights(presets::tiny_depth(), "model_final.pth"));
}

#[test]
fn train_rgbd_overrides_are_read() {
    let c = load_yaml(&test_fixture_dir("train_rgbd").join("config.yaml")).unwrap();
    assert_eq!(c.rpn.batch_size_per_image, 200_000);
    assert_eq!(c.roi_heads.batch_size_per_image, 8192);
    assert!(!c.input.color_augmentation && !c.input.perlin_distortion);
    assert!(c.weights.ends_with("tiny_rgbd/model_final.pth"), "{}", c.weights);
    // Everything else is the tiny RGB-D config.
    let mut expected = presets::tiny_rgbd();
    expected.rpn.batch_size_per_image = 200_000;
    expected.roi_heads.batch_size_per_image = 8192;
    expected.input.color_augmentation = false;
    expected.input.perlin_distortion = false;
    expected.weights = c.weights.clone();
    assert_eq!(c, expected);
}

#[test]
fn official_style_configs_equal_the_presets() {
    let weights = "detectron2://ImageNetPretrained/MSRA/R-50.pkl";
    let rgbd = load_yaml(&configs_dir().join("R50_rgbdconcat_mlc_occatmask_hom_concat.yaml")).unwrap();
    assert_eq!(rgbd, with_weights(presets::rgbd(), weights));
    let depth = load_yaml(&configs_dir().join("R50_depth_mlc_occatmask_hom_concat.yaml")).unwrap();
    assert_eq!(depth, with_weights(presets::depth(), weights));
}

#[test]
fn base_keys_are_inherited_and_overridden() {
    let dir = tempfile::tempdir().unwrap();
    let base = configs_dir().join("R50_rgbdconcat_mlc_occatmask_hom_concat.yaml");
    let child = write(
        dir.path(),
        "child.yaml",
        &format!("_BASE_: {:?}\nMODEL:\n  ROI_HEADS:\n    SCORE_THRESH_TEST: 0.5\n  RPN:\n    NMS_THRESH: 0.6\nTEST:\n  DETECTIONS_PER_IMAGE: 50\n", base.display().to_string()),
    );
    let c = load_yaml(&child).unwrap();
    assert_eq!((c.roi_heads.score_thresh_test, c.rpn.nms_thresh, c.roi_heads.detections_per_image), (0.5, 0.6, 50));
    // From the grand-parent (Base-RCNN-FPN) through the parent: unchanged official values.
    assert_eq!(c.anchors.sizes, presets::rgbd().anchors.sizes);
    assert_eq!(c.solver.steps, vec![60000, 80000]);

    let orphan = write(dir.path(), "orphan.yaml", "_BASE_: missing-base.yaml\n");
    let e = err_text(load_yaml(&orphan));
    assert!(e.contains("missing-base.yaml") && e.contains("orphan.yaml"), "{e}");
}

#[test]
fn the_base_alone_is_refused_for_its_standard_heads() {
    let e = err_text(load_yaml(&configs_dir().join("Base-RCNN-FPN.yaml")));
    assert!(e.contains("MODEL.ROI_HEADS.NAME") && e.contains("StandardROIHeads") && e.contains("Base-RCNN-FPN.yaml"), "{e}");
}

#[test]
fn malformed_yaml_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "broken.yaml", "MODEL:\n  RPN: [1, 2\n  ROI_HEADS: {\n");
    let e = err_text(load_yaml(&p));
    assert!(e.contains("broken.yaml") && e.contains("malformed YAML"), "{e}");
    let p = write(dir.path(), "scalar.yaml", "just a string\n");
    let e = err_text(load_yaml(&p));
    assert!(e.contains("scalar.yaml") && e.contains("not a mapping"), "{e}");
    let e = err_text(load_yaml(&dir.path().join("absent.yaml")));
    assert!(e.contains("absent.yaml"), "{e}");
}

#[test]
fn wrong_types_name_the_key_and_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("MODEL:\n  RPN:\n    BATCH_SIZE_PER_IMAGE: many\n", "MODEL.RPN.BATCH_SIZE_PER_IMAGE", "the string \"many\""),
        ("MODEL:\n  RPN:\n    BATCH_SIZE_PER_IMAGE: 2.5\n", "MODEL.RPN.BATCH_SIZE_PER_IMAGE", "the float 2.5"),
        ("MODEL:\n  ROI_HEADS:\n    NUM_CLASSES: -1\n", "MODEL.ROI_HEADS.NUM_CLASSES", "non-negative"),
        ("MODEL:\n  MASK_ON: 1\n", "MODEL.MASK_ON", "a bool"),
        ("MODEL:\n  PIXEL_MEAN: 127.5\n", "MODEL.PIXEL_MEAN", "a list"),
        ("INPUT:\n  IMG_SIZE: (640, 480, 3)\n", "INPUT.IMG_SIZE", "length 2"),
        ("MODEL:\n  ANCHOR_GENERATOR:\n    SIZES: [[16], [x]]\n", "MODEL.ANCHOR_GENERATOR.SIZES", "number"),
        ("MODEL:\n  PREDICTION_ORDER: [V, B]\n", "MODEL.PREDICTION_ORDER", "\"B\""),
        ("SOLVER:\n  BASE_LR: fast\n", "SOLVER.BASE_LR", "a number"),
    ];
    for (i, (text, key, what)) in cases.iter().enumerate() {
        let p = write(dir.path(), &format!("bad{i}.yaml"), text);
        let e = err_text(load_yaml(&p));
        assert!(e.contains(key) && e.contains(what) && e.contains(&format!("bad{i}.yaml")), "case {i}: {e}");
    }
}

/// Keys of the official config that this port does not read are accepted (a full `cfg.dump()`
/// holds hundreds of them); the keys it reads apply.
#[test]
fn unread_official_keys_are_accepted_and_read_keys_apply() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "extra.yaml",
        "MODEL:\n  FCOS:\n    NUM_CLASSES: whatever\n  DEPTH2RGB_GUIDANCE: false\n  ROI_HEADS:\n    NMS_THRESH_TEST: 0.3\nSOLVER:\n  BASE_LR: 1\n  STEPS: (10, 20)\nVERSION: 2\n",
    );
    let c = load_yaml(&p).unwrap();
    let mut expected = presets::rgbd();
    expected.roi_heads.nms_thresh_test = 0.3;
    expected.solver.base_lr = 1.0;
    expected.solver.steps = vec![10, 20];
    assert_eq!(c, expected);
}

/// Typos and made-up keys are refused as yacs refuses them: the key, the file that set it and
/// the nearest valid key; nothing is silently ignored.
#[test]
fn unknown_keys_and_empty_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("MODEL:\n  ROI_HEADS:\n    SCORE_THRESH_TST: 0.7\n", &["MODEL.ROI_HEADS.SCORE_THRESH_TST", "nearest valid key: MODEL.ROI_HEADS.SCORE_THRESH_TEST"][..]),
        ("MODLE:\n  WEIGHTS: w.pth\n", &["MODLE.WEIGHTS", "nearest valid key: MODEL.WEIGHTS"]),
        ("FOO_BAR: 3\n", &["unknown key FOO_BAR", "nearest valid key:"]),
        ("MODEL:\n  ROI_HEADS: 3\n", &["MODEL.ROI_HEADS is a group of keys, not a value"]),
        ("MODEL:\n  WEIGHTS:\n    PATH: w.pth\n", &["MODEL.WEIGHTS takes a value, not a mapping"]),
        ("model:\n  weights: w.pth\n", &["model.weights", "nearest valid key: MODEL.WEIGHTS"]),
        ("SOLVER:\n  BASE_LR: 0.1\n  MAX_ITERS: 5\nTEST:\n  DETECTION_PER_IMAGE: 5\n", &["2 config keys are not valid", "SOLVER.MAX_ITER", "TEST.DETECTIONS_PER_IMAGE"]),
    ];
    for (i, (text, needles)) in cases.iter().enumerate() {
        let name = format!("typo{i}.yaml");
        let e = err_text(load_yaml(&write(dir.path(), &name, text)));
        for n in needles.iter().copied().chain([name.as_str()]) {
            assert!(e.contains(n), "case {i}: {e:?} lacks {n:?}");
        }
    }
    // In a _BASE_ chain the message names the file that set the key.
    write(dir.path(), "base.yaml", "MODEL:\n  RPN:\n    NMS_THRES: 0.5\n");
    let child = write(dir.path(), "child.yaml", "_BASE_: base.yaml\nSEED: 3\n");
    let e = err_text(load_yaml(&child));
    assert!(e.contains("base.yaml: unknown key MODEL.RPN.NMS_THRES") && e.contains("MODEL.RPN.NMS_THRESH"), "{e}");
    // Empty files (nothing, comments only, an empty mapping) are errors, not the full-size default.
    for (name, text) in [("empty.yaml", ""), ("comments.yaml", "# nothing here\n"), ("braces.yaml", "{}\n")] {
        let e = err_text(load_yaml(&write(dir.path(), name, text)));
        assert!(e.contains(name) && e.contains("empty"), "{name}: {e}");
    }
    let e = format!("{:#}", resolve_config(write(dir.path(), "e2.yaml", "").to_str().unwrap()).unwrap_err());
    assert!(e.contains("e2.yaml") && e.contains("empty"), "{e}");
}

/// Every key of the fixtures' complete dumps and of the official configs is valid, and the
/// known-key list is exactly the dumps' leaves.
#[test]
fn known_keys_are_the_official_config() {
    fn leaves(prefix: &str, v: &serde_yaml::Value, out: &mut std::collections::BTreeSet<String>) {
        match v {
            serde_yaml::Value::Mapping(m) => {
                for (k, v) in m {
                    let k = match k {
                        serde_yaml::Value::String(s) => s.clone(),
                        other => serde_yaml::to_string(other).unwrap().trim().to_string(),
                    };
                    let k = k.as_str();
                    leaves(&if prefix.is_empty() { k.to_string() } else { format!("{prefix}.{k}") }, v, out);
                }
            }
            _ => {
                out.insert(prefix.to_string());
            }
        }
    }
    let known: std::collections::BTreeSet<String> = uoais::config::known_keys::known_keys().iter().map(|k| k.to_string()).collect();
    for name in ["tiny_rgbd", "tiny_depth", "train_rgbd"] {
        let text = std::fs::read_to_string(test_fixture_dir(name).join("config.yaml")).unwrap();
        let mut keys = Default::default();
        leaves("", &serde_yaml::from_str(&text).unwrap(), &mut keys);
        assert_eq!(keys, known, "{name}: the dump's keys and known_keys.txt differ");
    }
    // The official-style configs (one repeats a mapping, which serde_yaml refuses: load them).
    for e in std::fs::read_dir(configs_dir()).unwrap() {
        let p = e.unwrap().path();
        if let Err(e) = load_yaml(&p) {
            let e = format!("{e:#}");
            assert!(!e.contains("unknown key") && !e.contains("not valid"), "{}: {e}", p.display());
        }
    }
}

#[test]
fn inconsistent_configs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "w.yaml", "MODEL:\n  FPN:\n    OUT_CHANNELS: 128\n");
    let e = err_text(load_yaml(&p));
    assert!(e.contains("MODEL.FPN.OUT_CHANNELS") && e.contains("CONV_DIM"), "{e}");
    let p = write(dir.path(), "m.yaml", "INPUT:\n  DEPTH_ONLY: True\nMODEL:\n  BACKBONE:\n    NAME: build_resnet_fpn_backbone\n  PIXEL_MEAN: [1, 2, 3, 4, 5, 6]\n");
    let e = err_text(load_yaml(&p));
    assert!(e.contains("MODEL.PIXEL_MEAN") && e.contains("3 channels"), "{e}");
    let p = write(dir.path(), "b.yaml", "MODEL:\n  BACKBONE:\n    NAME: build_vovnet_fpn_backbone\n");
    let e = err_text(load_yaml(&p));
    assert!(e.contains("MODEL.BACKBONE.NAME") && e.contains("build_vovnet_fpn_backbone"), "{e}");
}

#[test]
fn rgb_only_configs_select_the_rgb_backbone() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "rgb.yaml", "MODEL:\n  BACKBONE:\n    NAME: build_resnet_fpn_backbone\nINPUT:\n  DEPTH: False\n");
    let c = load_yaml(&p).unwrap();
    assert_eq!(c.backbone.kind, uoais::config::BackboneKind::Rgb);
    assert_eq!((c.input.depth, c.input.depth_only), (false, false));
    assert_eq!(c.input.pixel_mean, vec![103.530, 116.280, 123.675]);
}

#[test]
fn resolve_config_takes_presets_and_paths() {
    assert_eq!(resolve_config("rgbd").unwrap(), presets::rgbd());
    assert_eq!(resolve_config("depth").unwrap(), presets::depth());
    let p = test_fixture_dir("tiny_depth").join("config.yaml");
    assert_eq!(resolve_config(p.to_str().unwrap()).unwrap(), with_weights(presets::tiny_depth(), "model_final.pth"));
    let e = format!("{:#}", resolve_config("no-such-config").unwrap_err());
    assert!(e.contains("no-such-config") && e.contains("preset"), "{e}");
}


/// The CPU training recipe of docs/train is the RGB-D preset with the fixtures' widths and
/// only the documented changes.
#[test]
fn small_cpu_training_config_is_the_reduced_width_rgbd_model() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/train/small_rgbd_320.yaml");
    let c = load_yaml(&path).unwrap();
    let tiny = uoais::config::presets::tiny_rgbd();
    assert_eq!(c.backbone.resnet.width_per_group, tiny.backbone.resnet.width_per_group);
    assert_eq!(c.backbone.resnet.stem_out_channels, tiny.backbone.resnet.stem_out_channels);
    assert_eq!(c.backbone.fpn_out_channels, tiny.backbone.fpn_out_channels);
    assert_eq!((c.box_head.conv_dim, c.box_head.fc_dim, c.mask_head.conv_dim), (32, 64, 32));
    assert_eq!(c.input.img_size, (320, 240));
    assert_eq!(c.backbone.resnet.freeze_at, 0);
    assert_eq!((c.rpn.post_nms_topk_train, c.roi_heads.batch_size_per_image), (500, 128));
    assert_eq!((c.solver.base_lr, c.solver.max_iter, c.solver.steps.clone()), (0.0025, 1150, vec![650]));
    // Everything else stays official.
    let rgbd = uoais::config::presets::rgbd();
    assert_eq!(c.solver.clip_value, rgbd.solver.clip_value);
    assert_eq!(c.solver.momentum, rgbd.solver.momentum);
    assert_eq!(c.input.depth_range, rgbd.input.depth_range);
}
