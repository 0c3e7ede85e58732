//! `uoais infer` end to end through the binary: outputs of the single-pair and folder modes, the
//! same instances as the library's `Predictor` and the reference's expected.json, and bad input
//! (images, depth units, weights, config, device) failing with a message that names the file and
//! no panic.

mod common;
use common::cli::{s};
use common::schema as schema_common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use uoais::output::predictions::ImagePredictions;
use uoais::cgnet::{foreground_mask, keep_instance, CgNet, OverlapRule};
use uoais::output::legend::LEGEND_HEIGHT;
use uoais::output::to_instances;
use uoais_dev::fixture::test_fixture_dir;

fn tiny() -> PathBuf {
    test_fixture_dir("tiny_rgbd")
}

/// The OSD sample frames (env override `UOAIS_OSD_SAMPLE`).
fn osd_sample() -> PathBuf {
    std::env::var_os("UOAIS_OSD_SAMPLE")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/osd_sample"))
}

/// `uoais infer` with the tiny model, 2 threads, plus `args`.
fn infer(args: &[&str]) -> Output {
    let t = tiny();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_uoais"));
    cmd.arg("infer").arg("--threads").arg("2");
    let has = |flag: &str| args.contains(&flag);
    if !has("--config") {
        cmd.arg("--config").arg(t.join("config.yaml"));
    }
    if !has("--weights") {
        cmd.arg("--weights").arg(t.join("model_final.pth"));
    }
    let out = cmd.args(args).output().expect("cannot run the uoais binary");
    println!("$ uoais infer {}\n{}{}", args.join(" "), String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    out
}

fn assert_ok(out: &Output) {
    assert!(out.status.success(), "infer failed: {}", String::from_utf8_lossy(&out.stderr));
}

/// Non-zero exit, no panic, and stderr holds every one of `needles`.
fn assert_fails(out: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected failure, got success; stderr: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}: {err}");
    }
}

/// Reads a predictions file `infer` wrote, after validating it against the JSON Schema.
fn read_json(path: &Path) -> ImagePredictions {
    schema_common::assert_valid_predictions(path);
    ImagePredictions::read(path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()))
}

/// A valid 480×640 record: every mask decodes at that size, scores descending.
fn check_record(p: &ImagePredictions) {
    assert_eq!((p.height, p.width), (480, 640));
    for i in &p.instances {
        assert_eq!(i.visible_mask.size, [480, 640]);
        assert_eq!(i.amodal_mask.size, [480, 640]);
        assert_eq!(i.invisible_mask.as_ref().map(|m| m.size), Some([480, 640]));
    }
    assert!(p.instances.windows(2).all(|w| w[0].score >= w[1].score), "scores not descending");
    let inst = to_instances(p).expect("masks decode");
    for k in 0..inst.len() {
        // The invisible region is amodal XOR visible, zeroed unless occluded.
        let xor = inst.amodal_masks[k].xor(&inst.visible_masks[k]).unwrap();
        let expect = if inst.occluded[k] { xor.count() } else { 0 };
        assert_eq!(inst.invisible_masks[k].count(), expect, "instance {k} invisible mask");
    }
}

fn png_size(path: &Path) -> (u32, u32) {
    image::image_dimensions(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn single_pair_writes_json_and_png() {
    let tmp = tempfile::tempdir().unwrap();
    let out_dir = tmp.path().join("out");
    let osd = osd_sample();
    let (rgb, depth) = (osd.join("image_color/test42.png"), osd.join("disparity/test42.png"));
    let out = infer(&["--rgb", s(&rgb), "--depth", s(&depth), "--out", s(&out_dir), "--score-thresh", "0", "--timings"]);
    assert_ok(&out);
    let p = read_json(&out_dir.join("test42.json"));
    assert_eq!(p.image, "test42.png");
    assert!(!p.instances.is_empty(), "score threshold 0 keeps the tiny model's detections");
    check_record(&p);
    assert_eq!(png_size(&out_dir.join("test42.png")), (3 * 640, 480 + LEGEND_HEIGHT));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let summary = format!("test42.png: {} instances ({} occluded)", p.instances.len(), p.instances.iter().filter(|i| i.occluded).count());
    assert!(stdout.contains(&summary), "summary line {summary:?} missing: {stdout}");
    assert!(stdout.contains("stages (s): preprocess"), "--timings prints the stages");
}

#[test]
fn folder_mode_writes_every_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let out_dir = tmp.path().join("out");
    let out = infer(&["--dir", s(&osd_sample()), "--out", s(&out_dir)]);
    assert_ok(&out);
    for stem in ["learn6", "test42"] {
        let p = read_json(&out_dir.join(format!("{stem}.json")));
        check_record(&p);
        assert!(p.instances.iter().all(|i| i.score > 0.5), "default score threshold 0.5");
        assert_eq!(png_size(&out_dir.join(format!("{stem}.png"))), (1920, 480 + LEGEND_HEIGHT));
    }
    let n = std::fs::read_dir(osd_sample().join("image_color")).unwrap().count();
    let files = std::fs::read_dir(&out_dir).unwrap().count();
    assert_eq!(files, 2 * n, "a JSON and a PNG per frame");
    assert!(String::from_utf8_lossy(&out.stdout).contains(&format!("{n} of {n} images written")));
}

#[test]
fn folder_mode_reports_bad_frames_and_continues() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("osd");
    std::fs::create_dir_all(dir.join("image_color")).unwrap();
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    let osd = osd_sample();
    std::fs::copy(osd.join("image_color/test42.png"), dir.join("image_color/a.png")).unwrap();
    std::fs::copy(osd.join("disparity/test42.png"), dir.join("depth/a.png")).unwrap();
    std::fs::write(dir.join("image_color/b.png"), b"not a png").unwrap();
    std::fs::copy(osd.join("disparity/test42.png"), dir.join("depth/b.png")).unwrap();
    std::fs::copy(osd.join("image_color/test42.png"), dir.join("image_color/c.png")).unwrap();
    let out_dir = tmp.path().join("out");
    let out = infer(&["--dir", s(&dir), "--out", s(&out_dir), "--no-vis"]);
    let bad = dir.join("image_color/b.png");
    let no_depth = dir.join("depth/c.png");
    assert_fails(&out, &[s(&bad), s(&no_depth), "2 of 3 images failed: b, c"]);
    check_record(&read_json(&out_dir.join("a.json")));
    assert!(!out_dir.join("a.png").exists(), "--no-vis");
    assert!(!out_dir.join("b.json").exists());
}

fn iou(a: [f64; 4], b: [f64; 4]) -> f64 {
    let inter = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0) * (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let area = |r: [f64; 4]| (r[2] - r[0]) * (r[3] - r[1]);
    inter / (area(a) + area(b) - inter)
}

#[test]
fn cli_matches_predictor_and_reference() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tiny();
    let out = infer(&["--rgb", s(&t.join("rgb.png")), "--depth", s(&t.join("depth.png")), "--out", s(tmp.path()), "--score-thresh", "0", "--no-vis"]);
    assert_ok(&out);
    let cli = read_json(&tmp.path().join("rgb.json"));

    // The library, in process, with the same thresholds.
    let mut cfg = uoais::config::yaml::resolve_config(s(&t.join("config.yaml"))).unwrap();
    (cfg.roi_heads.score_thresh_test, cfg.roi_heads.nms_thresh_test) = (0.0, 0.5);
    let predictor = uoais::predictor::Predictor::load(&cfg, &t.join("model_final.pth"), &candle_core::Device::Cpu).unwrap();
    let rgb = uoais::preprocess::read_rgb(&t.join("rgb.png")).unwrap();
    let depth = uoais::preprocess::read_depth(&t.join("depth.png"), uoais::preprocess::DepthScale::Auto).unwrap();
    let lib = uoais::output::from_instances("rgb.png", &predictor.predict(Some(&rgb), Some(&depth)).unwrap().instances);
    assert_eq!(cli.instances.len(), lib.instances.len());
    let (mut box_d, mut score_d) = (0f64, 0f64);
    for (c, l) in cli.instances.iter().zip(&lib.instances) {
        box_d = c.bbox.iter().zip(&l.bbox).map(|(a, b)| (a - b).abs()).fold(box_d, f64::max);
        score_d = score_d.max((c.score - l.score).abs());
        assert_eq!(c.occluded, l.occluded);
    }
    println!("CLI vs Predictor: {} instances, max |Δbox| {box_d:.2e}, max |Δscore| {score_d:.2e}", cli.instances.len());
    assert!(box_d <= 1e-3 && score_d <= 1e-5);
    let (ci, li) = (to_instances(&cli).unwrap(), to_instances(&lib).unwrap());
    for k in 0..ci.len() {
        assert!(ci.amodal_masks[k].iou(&li.amodal_masks[k]).unwrap() >= 0.99);
        assert!(ci.visible_masks[k].iou(&li.visible_masks[k]).unwrap() >= 0.99);
    }

    // The reference's final instances (expected.json, SCORE_THRESH_TEST 0, NMS 0.5).
    let text = std::fs::read_to_string(t.join("expected.json")).unwrap();
    let exp: serde_json::Value = serde_json::from_str(&text).unwrap();
    let refs = exp["instances"].as_array().unwrap();
    assert_eq!(refs.len(), cli.instances.len());
    let mut used = vec![false; refs.len()];
    let (mut worst_iou, mut worst_score, mut worst_area) = (1f64, 0f64, 0f64);
    for (k, r) in refs.iter().enumerate() {
        let rb: Vec<f64> = r["box_xyxy"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let rb = [rb[0], rb[1], rb[2], rb[3]];
        let (j, best) = (0..cli.instances.len())
            .filter(|&j| !used[j])
            .map(|j| (j, iou(rb, cli.instances[j].bbox)))
            .fold((usize::MAX, -1.0), |a, b| if b.1 > a.1 { b } else { a });
        assert!(best >= 0.98, "reference instance {k}: best box IoU {best}");
        used[j] = true;
        let c = &cli.instances[j];
        worst_iou = worst_iou.min(best);
        worst_score = worst_score.max((c.score - r["score"].as_f64().unwrap()).abs());
        assert_eq!(c.occluded, r["occlusion_label"].as_i64() == Some(1), "reference instance {k}: occlusion label");
        for (mask, key) in [(&ci.amodal_masks[j], "amodal_area"), (&ci.visible_masks[j], "visible_area"), (&ci.invisible_masks[j], "occluded_area")] {
            let want = r[key].as_f64().unwrap();
            let d = (mask.count() as f64 - want).abs();
            worst_area = worst_area.max(d / want.max(1.0));
            assert!(d <= (0.01 * want).max(12.0), "reference instance {k}: {key} {} vs {want}", mask.count());
        }
    }
    println!("CLI vs expected.json: min box IoU {worst_iou:.5}, max |Δscore| {worst_score:.2e}, max relative area diff {worst_area:.4}");
    assert!(worst_score <= 1e-3);
}

/// `--cgnet` keeps exactly the instances whose visible mask lies at least half on the library's
/// CG-Net foreground (run_on_OSD.py's rule), on the CG-Net fixture's scene 1 (seeded-random
/// CG-Net weights; 44 % of the image is foreground).
#[test]
fn cgnet_filter_keeps_what_the_rule_keeps() {
    let tmp = tempfile::tempdir().unwrap();
    let (t, pre) = (tiny(), test_fixture_dir("preprocess"));
    let (rgb_p, depth_p, cg_path) = (pre.join("cgnet_scene1_rgb.png"), pre.join("depth0_mm.png"), pre.join("cgnet_random.pth"));
    let out = infer(&["--rgb", s(&rgb_p), "--depth", s(&depth_p), "--out", s(tmp.path()), "--score-thresh", "0", "--no-vis", "--cgnet", s(&cg_path)]);
    assert_ok(&out);
    let filtered = read_json(&tmp.path().join("cgnet_scene1_rgb.json"));

    let mut cfg = uoais::config::yaml::resolve_config(s(&t.join("config.yaml"))).unwrap();
    (cfg.roi_heads.score_thresh_test, cfg.roi_heads.nms_thresh_test) = (0.0, 0.5);
    let dev = candle_core::Device::Cpu;
    let predictor = uoais::predictor::Predictor::load(&cfg, &t.join("model_final.pth"), &dev).unwrap();
    let rgb = uoais::preprocess::read_rgb(&rgb_p).unwrap();
    let depth = uoais::preprocess::read_depth(&depth_p, uoais::preprocess::DepthScale::Auto).unwrap();
    let pred = predictor.predict(Some(&rgb), Some(&depth)).unwrap();
    let tensors: std::collections::HashMap<String, candle_core::Tensor> =
        candle_core::pickle::read_all_with_key(&cg_path, Some("model")).unwrap().into_iter().collect();
    let net = CgNet::load(candle_nn::VarBuilder::from_tensors(tensors, candle_core::DType::F32, &dev)).unwrap();
    let fg = foreground_mask(&net, &pred.input, &dev).unwrap();
    let all = &pred.instances;
    let kept: Vec<usize> = (0..all.len()).filter(|&k| keep_instance(&all.visible_masks[k].to_bytes(), &fg.data, OverlapRule::RemoveBelowHalf)).collect();
    println!("CG-Net keeps {} of {}", kept.len(), all.len());
    assert!(!kept.is_empty() && kept.len() < all.len(), "the scene should exercise both outcomes");
    assert_eq!(filtered.instances.len(), kept.len());
    for (f, &k) in filtered.instances.iter().zip(&kept) {
        assert!(f.bbox.iter().zip(&all.boxes[k]).all(|(a, &b)| (a - b as f64).abs() < 1e-3), "kept instance {k}");
    }
    let removed = format!("{} removed by CG-Net", all.len() - kept.len());
    assert!(String::from_utf8_lossy(&out.stdout).contains(&removed));
}

// ---- bad input -------------------------------------------------------------------------------

fn write_rgb(path: &Path, w: u32, h: u32) {
    image::RgbImage::from_pixel(w, h, image::Rgb([90, 120, 150])).save(path).unwrap();
}

fn write_depth16(path: &Path, w: u32, h: u32, mm: u16) {
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(w, h, image::Luma([mm])).save(path).unwrap();
}

/// A 16-bit depth PNG whose values rise from `lo` to `hi` along each row (a tilted plane).
fn write_depth16_ramp(path: &Path, w: u32, h: u32, lo: u16, hi: u16) {
    let v = |x: u32| lo + ((hi - lo) as u32 * x / (w - 1).max(1)) as u16;
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(w, h, |x, _| image::Luma([v(x)])).save(path).unwrap();
}

/// A little-endian float32 (H, W) .npy file.
fn write_npy_f32(path: &Path, h: usize, w: usize, value: impl Fn(usize) -> f32) {
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({h}, {w}), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for i in 0..h * w {
        bytes.extend_from_slice(&value(i).to_le_bytes());
    }
    std::fs::write(path, bytes).unwrap();
}

/// Runs infer on one pair; outputs go below the pair's folder.
fn infer_pair(rgb: &Path, depth: &Path, extra: &[&str]) -> Output {
    let out_dir = rgb.parent().unwrap().join("out");
    let mut args = vec!["--rgb", s(rgb), "--depth", s(depth), "--out", s(&out_dir), "--no-vis"];
    args.extend_from_slice(extra);
    infer(&args)
}

#[test]
fn bad_images_and_depth_fail_with_the_file_named() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let (rgb, depth) = (d.join("rgb.png"), d.join("depth.png"));
    write_rgb(&rgb, 640, 480);
    write_depth16_ramp(&depth, 640, 480, 600, 1200);

    let small = d.join("small_rgb.png");
    write_rgb(&small, 320, 240);
    assert_fails(&infer_pair(&small, &depth, &[]), &[s(&small), s(&depth), "320x240", "640x480", "same size"]);

    let missing = d.join("missing.png");
    assert_fails(&infer_pair(&missing, &depth, &[]), &[s(&missing), "cannot read"]);
    assert_fails(&infer_pair(&rgb, &missing, &[]), &[s(&missing), "cannot read"]);

    let corrupt = d.join("corrupt.png");
    let real = std::fs::read(&rgb).unwrap();
    std::fs::write(&corrupt, &real[..real.len() / 2]).unwrap();
    assert_fails(&infer_pair(&corrupt, &depth, &[]), &[s(&corrupt), "not a readable image"]);

    let eight = d.join("depth8.png");
    image::GrayImage::from_pixel(640, 480, image::Luma([128])).save(&eight).unwrap();
    assert_fails(&infer_pair(&rgb, &eight, &[]), &[s(&eight), "8-bit", "--depth-scale"]);

    let nan = d.join("nan.npy");
    write_npy_f32(&nan, 480, 640, |i| if i % 7 == 0 { f32::NAN } else { 800.0 });
    assert_fails(&infer_pair(&rgb, &nan, &[]), &[s(&nan), "NaN", "--nan-as-invalid"]);

    let metres = d.join("metres.npy");
    write_npy_f32(&metres, 480, 640, |i| 0.5 + (i % 640) as f32 / 640.0);
    assert_fails(&infer_pair(&rgb, &metres, &[]), &[s(&metres), "metres", "--depth-scale 1000"]);

    let zero = d.join("zero.png");
    write_depth16(&zero, 640, 480, 0);
    assert_fails(&infer_pair(&rgb, &zero, &[]), &[s(&zero), "no valid pixel"]);

    let rgb_text = d.join("notes.txt");
    std::fs::write(&rgb_text, "hello").unwrap();
    assert_fails(&infer_pair(&rgb_text, &depth, &[]), &[s(&rgb_text)]);
}

#[test]
fn explicit_depth_flags_accept_what_auto_refuses() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let rgb = d.join("rgb.png");
    write_rgb(&rgb, 640, 480);
    let metres = d.join("metres.npy");
    write_npy_f32(&metres, 480, 640, |i| if i % 5 == 0 { f32::NAN } else { 0.5 + (i % 640) as f32 / 640.0 });
    let out = infer_pair(&rgb, &metres, &["--depth-scale", "1000", "--nan-as-invalid"]);
    assert_ok(&out);
    let by_factor = read_json(&d.join("out/rgb.json"));
    check_record(&by_factor);
    // The unit by name, under either spelling of the option: the same result as the factor.
    for flag in ["--depth-unit", "--depth-scale"] {
        assert_ok(&infer_pair(&rgb, &metres, &[flag, "m", "--nan-as-invalid"]));
        let scores = |p: &ImagePredictions| p.instances.iter().map(|i| (i.score, i.bbox)).collect::<Vec<_>>();
        assert_eq!(scores(&read_json(&d.join("out/rgb.json"))), scores(&by_factor), "{flag} m");
    }
    assert_fails(&infer_pair(&rgb, &metres, &["--depth-scale=-3"]), &["depth scale must be"]);
    assert_fails(&infer_pair(&rgb, &metres, &["--depth-unit", "furlong"]), &["a unit (mm, cm, m, 0.1mm)", "furlong"]);
}

#[test]
fn bad_weights_config_and_device_fail_cleanly() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let t = tiny();
    let (rgb, depth) = (t.join("rgb.png"), t.join("depth.png"));
    let out_dir = d.join("out");
    let pair = |extra: &[&str]| {
        let mut args = vec!["--rgb", s(&rgb), "--depth", s(&depth), "--out", s(&out_dir), "--no-vis"];
        args.extend_from_slice(extra);
        infer(&args)
    };

    let truncated = d.join("truncated.pth");
    let bytes = std::fs::read(t.join("model_final.pth")).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 3]).unwrap();
    assert_fails(&pair(&["--weights", s(&truncated)]), &[s(&truncated)]);

    let foreign = test_fixture_dir("preprocess").join("cgnet_random.pth");
    assert_fails(&pair(&["--weights", s(&foreign)]), &[s(&foreign), "missing"]);

    let missing = d.join("nope.pth");
    assert_fails(&pair(&["--weights", s(&missing)]), &[s(&missing), "does not exist"]);

    let yaml = d.join("broken.yaml");
    std::fs::write(&yaml, "MODEL:\n  ROI_HEADS: [unclosed\n   : : :\n").unwrap();
    assert_fails(&pair(&["--config", s(&yaml)]), &[s(&yaml)]);
    assert_fails(&pair(&["--config", "no_such_preset"]), &["no_such_preset"]);

    assert_fails(&pair(&["--score-thresh", "1.5"]), &["score threshold", "1.5"]);

    if !cfg!(feature = "cuda") {
        assert_fails(&pair(&["--device", "cuda"]), &["this build has no CUDA support", "--features cuda"]);
    }

    // CG-Net weights that are a UOAIS-Net checkpoint.
    assert_fails(&pair(&["--cgnet", s(&t.join("model_final.pth"))]), &["CG-Net", s(&t.join("model_final.pth"))]);
    assert!(!out_dir.join("rgb.json").exists(), "nothing is written when loading fails");
}

#[test]
fn original_size_maps_results_to_the_input_resolution() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    // A 320×240 pair (half the network size): results at 320×240 with --original-size.
    let t = tiny();
    let rgb = image::open(t.join("rgb.png")).unwrap().to_rgb8();
    let small_rgb = image::imageops::resize(&rgb, 320, 240, image::imageops::FilterType::Nearest);
    let (rp, dp) = (d.join("small.png"), d.join("small_depth.png"));
    small_rgb.save(&rp).unwrap();
    let depth = image::open(t.join("depth.png")).unwrap().to_luma16();
    image::imageops::resize(&depth, 320, 240, image::imageops::FilterType::Nearest).save(&dp).unwrap();
    let out_dir = d.join("out");
    let out = infer(&["--rgb", s(&rp), "--depth", s(&dp), "--out", s(&out_dir), "--score-thresh", "0", "--original-size"]);
    assert_ok(&out);
    let p = read_json(&out_dir.join("small.json"));
    assert_eq!((p.height, p.width), (240, 320));
    assert!(!p.instances.is_empty());
    for i in &p.instances {
        assert_eq!(i.amodal_mask.size, [240, 320]);
        assert!(i.bbox[0] >= 0.0 && i.bbox[1] >= 0.0 && i.bbox[2] <= 320.0 && i.bbox[3] <= 240.0);
    }
    let inst = to_instances(&p).unwrap();
    assert!(inst.amodal_masks.iter().any(|m| m.count() > 0));
    assert_eq!(png_size(&out_dir.join("small.png")), (3 * 320, 240 + LEGEND_HEIGHT));
    assert!(String::from_utf8_lossy(&out.stdout).contains("at 320x240"));
}

/// Depth that cannot be millimetres, and a depth map given as colour: refused before the model
/// loads, with the file, the statistics and the fix, and nothing written. `--accept-depth`
/// runs anyway.
#[test]
fn implausible_depth_and_depth_as_colour_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let (w, h) = (64u32, 48u32);
    let rgb = d.join("rgb.png");
    write_rgb(&rgb, w, h);
    let out_dir = d.join("out");
    let refused = |rgb: &Path, depth: &Path, needles: &[&str]| {
        let out = infer_pair(rgb, depth, &[]);
        assert_eq!(out.status.code(), Some(1), "exit code");
        assert_fails(&out, needles);
        assert!(!out_dir.exists(), "nothing is written for a refused input");
    };
    let common = ["Statistics:", "[250, 1500] mm", "--accept-depth"];
    let with = |file: &Path, extra: &[&'static str]| -> Vec<String> {
        std::iter::once(s(file).to_string()).chain(common.iter().chain(extra).map(|x| x.to_string())).collect()
    };
    let check = |depth: &Path, extra: &[&'static str]| {
        let needles = with(depth, extra);
        refused(&rgb, depth, &needles.iter().map(|x| x.as_str()).collect::<Vec<_>>());
    };

    let tenth = d.join("tenth_mm.png");
    write_depth16_ramp(&tenth, w, h, 6000, 14000);
    check(&tenth, &["within the model's range", "--depth-scale 0.1 "]);
    let invalid = d.join("all65535.png");
    write_depth16(&invalid, w, h, 65535);
    check(&invalid, &["flat", "65535", "no measurement"]);
    let flat = d.join("flat.png");
    write_depth16(&flat, w, h, 800);
    check(&flat, &["flat", "single value 800"]);
    let disparity = d.join("disparity.npy");
    write_npy_f32(&disparity, h as usize, w as usize, |i| 10.0 + 190.0 * (i % w as usize) as f32 / (w - 1) as f32);
    check(&disparity, &["disparity", "focal length"]);

    // A 16-bit depth PNG as --rgb.
    let depth = d.join("depth.png");
    write_depth16_ramp(&depth, w, h, 600, 1200);
    refused(&depth, &depth, &[s(&depth), "16-bit single-channel", "--depth"]);

    // The explicit fix and the override run.
    assert_ok(&infer_pair(&rgb, &tenth, &["--depth-scale", "0.1"]));
    assert!(out_dir.join("rgb.json").exists());
    std::fs::remove_dir_all(&out_dir).unwrap();
    assert_ok(&infer_pair(&rgb, &flat, &["--accept-depth"]));
    assert!(out_dir.join("rgb.json").exists());
}

/// A config with a typo, a made-up key or nothing in it stops `infer` before anything runs.
#[test]
fn config_typos_and_empty_configs_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let t = tiny();
    let out_dir = d.join("out");
    let base = t.join("config.yaml");
    let cases = [
        ("typo.yaml", format!("_BASE_: {}\nMODEL:\n  ROI_HEADS:\n    SCORE_THRESH_TST: 0.7\n", base.display()), vec!["MODEL.ROI_HEADS.SCORE_THRESH_TST", "nearest valid key: MODEL.ROI_HEADS.SCORE_THRESH_TEST"]),
        ("madeup.yaml", format!("_BASE_: {}\nMY_SETTINGS:\n  SPEED: fast\n", base.display()), vec!["unknown key MY_SETTINGS.SPEED", "nearest valid key"]),
        ("empty.yaml", String::new(), vec!["empty"]),
    ];
    for (name, text, needles) in &cases {
        let cfg = d.join(name);
        std::fs::write(&cfg, text).unwrap();
        let out = infer(&["--config", s(&cfg), "--rgb", s(&t.join("rgb.png")), "--depth", s(&t.join("depth.png")), "--out", s(&out_dir)]);
        assert_eq!(out.status.code(), Some(1));
        let mut all = needles.clone();
        all.push(s(&cfg));
        assert_fails(&out, &all);
        assert!(!out_dir.exists(), "{name}: nothing written");
    }
}

/// Results are in the input image's pixel frame by default; `--network-size` gives the
/// official scripts' 640×480 (boxes scaled by the size ratio, same instances).
#[test]
fn results_are_in_the_input_frame_unless_network_size() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let t = tiny();
    let rgb = image::open(t.join("rgb.png")).unwrap().to_rgb8();
    let depth = image::open(t.join("depth.png")).unwrap().to_luma16();
    let (rp, dp) = (d.join("wide.png"), d.join("wide_depth.png"));
    // 960×540: another aspect ratio than the network's 4:3.
    image::imageops::resize(&rgb, 960, 540, image::imageops::FilterType::Nearest).save(&rp).unwrap();
    image::imageops::resize(&depth, 960, 540, image::imageops::FilterType::Nearest).save(&dp).unwrap();
    let run = |name: &str, extra: &[&str]| {
        let out_dir = d.join(name);
        let mut args = vec!["--rgb", s(&rp), "--depth", s(&dp), "--out", s(&out_dir), "--score-thresh", "0"];
        args.extend_from_slice(extra);
        let out = infer(&args);
        assert_ok(&out);
        (read_json(&out_dir.join("wide.json")), png_size(&out_dir.join("wide.png")), String::from_utf8_lossy(&out.stdout).into_owned())
    };
    let (input, input_png, stdout) = run("input", &[]);
    assert_eq!((input.height, input.width), (540, 960));
    assert_eq!(input_png, (3 * 960, 540 + LEGEND_HEIGHT));
    assert!(stdout.contains("at 960x540"), "{stdout}");
    let (net, net_png, _) = run("network", &["--network-size"]);
    assert_eq!((net.height, net.width), (480, 640));
    check_record(&net);
    assert_eq!(net_png, (3 * 640, 480 + LEGEND_HEIGHT));
    assert!(!input.instances.is_empty());
    assert_eq!(input.instances.len(), net.instances.len());
    for (a, b) in input.instances.iter().zip(&net.instances) {
        assert_eq!(a.visible_mask.size, [540, 960]);
        let (sx, sy) = (960.0 / 640.0, 540.0 / 480.0);
        let want = [b.bbox[0] * sx, b.bbox[1] * sy, b.bbox[2] * sx, b.bbox[3] * sy];
        for k in 0..4 {
            assert!((a.bbox[k] - want[k]).abs() < 1e-3, "box {:?} vs scaled {want:?}", a.bbox);
        }
        assert!((a.score - b.score).abs() < 1e-9);
    }
}

/// Issue 12: the occlusion graph is always in the JSON; `--intrinsics` adds the 3-D section
/// (also from a ROS CameraInfo JSON), `--plane-filter` the table plane; `--vis-graph` draws.
#[test]
fn occlusion_graph_geometry_and_plane_sections() {
    let tmp = tempfile::tempdir().unwrap();
    let osd = osd_sample();
    let (rgb, depth) = (osd.join("image_color/test42.png"), osd.join("disparity/test42.png"));
    let out_dir = tmp.path().join("a");
    let out = infer(&["--rgb", s(&rgb), "--depth", s(&depth), "--out", s(&out_dir), "--score-thresh", "0", "--vis-graph"]);
    assert_ok(&out);
    let p = read_json(&out_dir.join("test42.json"));
    let g = p.occlusion_graph.as_ref().expect("occlusion_graph section");
    assert_eq!((g.num_instances, g.layers.len()), (p.instances.len(), p.instances.len()));
    assert!(g.used_depth);
    assert!(p.geometry.is_none());
    assert_eq!(png_size(&out_dir.join("test42.png")), (3 * 640, 480 + LEGEND_HEIGHT));

    let info = tmp.path().join("camera_info.json");
    std::fs::write(&info, r#"{"height": 480, "width": 640, "K": [615.0, 0, 320.0, 0, 615.0, 240.0, 0, 0, 1]}"#).unwrap();
    for (k, intr) in [("b", "615,615,320,240"), ("c", s(&info))] {
        let out_dir = tmp.path().join(k);
        let clouds = tmp.path().join(format!("{k}_ply"));
        let out = infer(&["--rgb", s(&rgb), "--depth", s(&depth), "--out", s(&out_dir), "--score-thresh", "0", "--intrinsics", intr, "--plane-filter", "--point-clouds", s(&clouds)]);
        assert_ok(&out);
        let q = read_json(&out_dir.join("test42.json"));
        let geo = q.geometry.as_ref().expect("geometry section");
        for (i, gi) in geo.instances.iter().enumerate() {
            let ply = std::fs::read_to_string(clouds.join(format!("test42_{i}.ply"))).unwrap();
            assert!(ply.starts_with("ply\n") && ply.contains(&format!("element vertex {}\n", gi.points)), "{i}");
            assert_eq!(ply.lines().count(), 8 + gi.points);
        }
        assert_eq!(geo.instances.len(), q.instances.len());
        assert_eq!((geo.intrinsics.fx, geo.intrinsics.cy), (615.0, 240.0));
        let plane = geo.table_plane.as_ref().expect("table plane");
        assert_eq!(q.instances.len() + plane.removed_instances, p.instances.len());
        assert!((plane.normal.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-9 && plane.d > 0.0);
        for gi in geo.instances.iter().filter(|g| g.points > 0) {
            let c = gi.centroid_m.unwrap();
            assert!(c[2] > 0.2 && c[2] < 10.0, "centroid depth {c:?} in metres");
        }
    }
    let bad = infer(&["--rgb", s(&rgb), "--depth", s(&depth), "--out", s(&tmp.path().join("d")), "--intrinsics", "615,615,320"]);
    assert_fails(&bad, &["fx,fy,cx,cy"]);
}
