//! Preprocessing parity with the official scripts (OpenCV 4.8.1 / NumPy) on the golden files of
//! tests/fixtures/preprocess, tiny_rgbd and tiny_depth, plus input validation errors.

use std::path::{Path, PathBuf};
use uoais::preprocess::depth::normalize_depth_u16;
use uoais::preprocess::inpaint::inpaint_depth;
use uoais::preprocess::resize::{resize_bilinear_u8, resize_nearest_u8};
use uoais::preprocess::ImageU8;
use uoais_dev::fixture::test_fixture_dir;

fn preprocess_dir() -> PathBuf {
    test_fixture_dir("preprocess")
}

/// A 3-channel fixture PNG as the array cv2 wrote (B, G, R order).
fn read_bgr_png(path: &Path) -> ImageU8 {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgb8();
    let (w, h) = img.dimensions();
    ImageU8::new(h as usize, w as usize, 3, img.into_raw()).unwrap().reversed_channels()
}

fn read_u16_png(path: &Path) -> (usize, usize, Vec<u16>) {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_luma16();
    let (w, h) = img.dimensions();
    (h as usize, w as usize, img.into_raw())
}

/// Number of differing bytes, printed with the first few positions.
fn diff_count(name: &str, ours: &ImageU8, reference: &ImageU8) -> usize {
    assert_eq!((ours.height, ours.width, ours.channels), (reference.height, reference.width, reference.channels), "{name}: shape");
    let mut n = 0;
    let mut shown = 0;
    for (k, (a, b)) in ours.data.iter().zip(&reference.data).enumerate() {
        if a != b {
            n += 1;
            if shown < 8 {
                let px = k / ours.channels;
                println!("  {name}: (y {}, x {}, c {}) ours {a} ref {b}", px / ours.width, px % ours.width, k % ours.channels);
                shown += 1;
            }
        }
    }
    println!("{name:<40} differing bytes: {n}");
    n
}

#[test]
fn depth_normalize_and_inpaint_match_opencv() {
    let dir = preprocess_dir();
    let mut total = 0;
    for k in 0..3 {
        let (h, w, mm) = read_u16_png(&dir.join(format!("depth{k}_mm.png")));
        let norm = normalize_depth_u16(&mm, h, w).unwrap();
        let ref_norm = read_bgr_png(&dir.join(format!("depth{k}_normalized.png")));
        assert_eq!(diff_count(&format!("depth{k}_normalized"), &norm, &ref_norm), 0);
        let t0 = std::time::Instant::now();
        let inp = inpaint_depth(&norm).unwrap();
        println!("inpaint depth{k}: {:.1} ms", t0.elapsed().as_secs_f64() * 1e3);
        let ref_inp = read_bgr_png(&dir.join(format!("depth{k}_inpainted.png")));
        total += diff_count(&format!("depth{k}_inpainted"), &inp, &ref_inp);
    }
    assert_eq!(total, 0);
}

#[test]
fn resize_and_inpaint_other_sizes_match_opencv() {
    let dir = preprocess_dir();
    let mut total = 0;
    for (w, h) in [(1280, 720), (848, 480)] {
        let rgb = read_bgr_png(&dir.join(format!("rgb_{w}x{h}.png")));
        let ours = resize_bilinear_u8(&rgb, 640, 480).unwrap();
        total += diff_count(&format!("rgb_{w}x{h}_resized"), &ours, &read_bgr_png(&dir.join(format!("rgb_{w}x{h}_resized.png"))));

        let (dh, dw, mm) = read_u16_png(&dir.join(format!("depth_{w}x{h}_mm.png")));
        let norm = normalize_depth_u16(&mm, dh, dw).unwrap();
        total += diff_count(&format!("depth_{w}x{h}_normalized"), &norm, &read_bgr_png(&dir.join(format!("depth_{w}x{h}_normalized.png"))));
        let resized = resize_nearest_u8(&norm, 640, 480).unwrap();
        total += diff_count(
            &format!("depth_{w}x{h}_normalized_resized"),
            &resized,
            &read_bgr_png(&dir.join(format!("depth_{w}x{h}_normalized_resized.png"))),
        );
        let inp = inpaint_depth(&resized).unwrap();
        total += diff_count(&format!("depth_{w}x{h}_inpainted"), &inp, &read_bgr_png(&dir.join(format!("depth_{w}x{h}_inpainted.png"))));
    }
    assert_eq!(total, 0);
}

// ---------------------------------------------------------------------------------------------
// Full pipeline through the readers.

use candle_core::{DType, Device, Tensor};
use uoais::preprocess::io::DepthOptions;
use uoais::preprocess::npy::{write_npy_f32, write_npy_u16};
use uoais::preprocess::{
    check_pair, prepare_with, read_depth, read_depth_with, read_rgb, DepthImage, DepthScale, InputError, InputLayout, InputSpec,
    ModelInput, RgbImage,
};

/// The input settings of a fixture's config.yaml (MODEL.PIXEL_MEAN/STD, INPUT.IMG_SIZE).
fn fixture_spec(dir: &Path) -> InputSpec {
    let text = std::fs::read_to_string(dir.join("config.yaml")).unwrap();
    let y: serde_yaml::Value = serde_yaml::from_str(&text).unwrap();
    let floats = |v: &serde_yaml::Value| -> Vec<f32> { v.as_sequence().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect() };
    let mean = floats(&y["MODEL"]["PIXEL_MEAN"]);
    let std = floats(&y["MODEL"]["PIXEL_STD"]);
    let size = y["INPUT"]["IMG_SIZE"].as_sequence().unwrap();
    let layout = if y["INPUT"]["DEPTH_ONLY"].as_bool().unwrap() { InputLayout::Depth } else { InputLayout::RgbD };
    InputSpec {
        layout,
        img_size: (size[0].as_u64().unwrap() as usize, size[1].as_u64().unwrap() as usize),
        pixel_mean: mean,
        pixel_std: std,
        size_divisibility: 32,
    }
}

fn tensor_hwc(t: &Tensor) -> ImageU8 {
    let dims = t.dims().to_vec();
    assert_eq!(dims.len(), 3, "expected H×W×C");
    let data = t.flatten_all().unwrap().to_vec1::<u8>().unwrap();
    ImageU8::new(dims[0], dims[1], dims[2], data).unwrap()
}

fn check_fixture_inputs(name: &str) {
    let dir = test_fixture_dir(name);
    let fx = uoais_dev::fixture::Fixture::open(&dir).unwrap();
    let spec = fixture_spec(&dir);
    assert_eq!(spec, InputSpec::official(spec.layout), "{name}: config.yaml input settings are the official ones");
    let rgb = read_rgb(&dir.join("rgb.png")).unwrap();
    let depth = read_depth(&dir.join("depth.png"), DepthScale::Auto).unwrap();
    check_pair(&dir.join("rgb.png"), &rgb, &dir.join("depth.png"), &depth).unwrap();
    let input = prepare_with(Some(&rgb), Some(&depth), &spec).unwrap();

    let ref_bgr = tensor_hwc(fx.get("input.rgb_bgr_uint8").unwrap());
    let ref_depth = tensor_hwc(fx.get("input.depth_normalized_uint8").unwrap());
    assert_eq!(diff_count(&format!("{name} input.rgb_bgr_uint8"), input.bgr.as_ref().unwrap(), &ref_bgr), 0);
    assert_eq!(diff_count(&format!("{name} input.depth_normalized_uint8"), input.depth.as_ref().unwrap(), &ref_depth), 0);

    // The model input and the normalised tensor, derived from the reference tensors as the
    // fixture README states (concat for RGB-D, depth alone for the depth model).
    let ref_hwc = match spec.layout {
        InputLayout::RgbD => Tensor::cat(&[fx.get("input.rgb_bgr_uint8").unwrap(), fx.get("input.depth_normalized_uint8").unwrap()], 2).unwrap(),
        _ => fx.get("input.depth_normalized_uint8").unwrap().clone(),
    };
    let hwc = input.hwc_uint8().unwrap();
    assert_eq!(diff_count(&format!("{name} input.model_input_hwc_uint8"), &hwc, &tensor_hwc(&ref_hwc)), 0);
    let c = spec.layout.channels();
    let mean = Tensor::from_vec(spec.pixel_mean.clone(), (1, c, 1, 1), &Device::Cpu).unwrap();
    let std = Tensor::from_vec(spec.pixel_std.clone(), (1, c, 1, 1), &Device::Cpu).unwrap();
    let ref_norm = ref_hwc.to_dtype(DType::F32).unwrap().permute((2, 0, 1)).unwrap().unsqueeze(0).unwrap();
    let ref_norm = ref_norm.broadcast_sub(&mean).unwrap().broadcast_div(&std).unwrap();
    let ours = input.to_tensor_with(&spec, &Device::Cpu).unwrap();
    assert_eq!(ours.dims(), &[1, c, 480, 640]);
    let max_diff = (ours - ref_norm).unwrap().abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar::<f32>().unwrap();
    println!("{name} input.normalized max|Δ| {max_diff:e}");
    assert_eq!(max_diff, 0.0);
}

#[test]
fn tiny_rgbd_inputs_exact() {
    check_fixture_inputs("tiny_rgbd");
}

#[test]
fn tiny_depth_inputs_exact() {
    check_fixture_inputs("tiny_depth");
}

#[test]
fn full_pipeline_from_files_matches_opencv() {
    let dir = preprocess_dir();
    let spec = InputSpec::official(InputLayout::RgbD);
    for (w, h) in [(1280, 720), (848, 480)] {
        let rgb = read_rgb(&dir.join(format!("rgb_{w}x{h}.png"))).unwrap();
        let depth = read_depth(&dir.join(format!("depth_{w}x{h}_mm.png")), DepthScale::Auto).unwrap();
        let t0 = std::time::Instant::now();
        let input = prepare_with(Some(&rgb), Some(&depth), &spec).unwrap();
        println!("prepare {w}x{h}: {:.1} ms (1 thread)", t0.elapsed().as_secs_f64() * 1e3);
        let n = diff_count(&format!("prepare rgb {w}x{h}"), input.bgr.as_ref().unwrap(), &read_bgr_png(&dir.join(format!("rgb_{w}x{h}_resized.png"))))
            + diff_count(
                &format!("prepare depth {w}x{h}"),
                input.depth.as_ref().unwrap(),
                &read_bgr_png(&dir.join(format!("depth_{w}x{h}_inpainted.png"))),
            );
        assert_eq!(n, 0);
    }
    // depth0 keeps exactly one zero pixel after inpainting (README): OpenCV's value rounds to 0.
    let depth = read_depth(&dir.join("depth0_mm.png"), DepthScale::Auto).unwrap();
    let input = prepare_with(None, Some(&depth), &InputSpec::official(InputLayout::Depth)).unwrap();
    let zeros = input.depth.as_ref().unwrap().data.chunks_exact(3).filter(|p| *p == [0, 0, 0]).count();
    assert_eq!(zeros, 1);
}

// ---------------------------------------------------------------------------------------------
// Tensor layout, normalisation and padding.

fn synthetic_input(w: usize, h: usize, layout: InputLayout) -> (InputSpec, ModelInput) {
    let rgb: Vec<u8> = (0..w * h * 3).map(|k| (k * 7 % 251) as u8).collect();
    let rgb = RgbImage::new(h, w, rgb).unwrap();
    let mm: Vec<f32> = (0..w * h).map(|k| 300.0 + (k % 1100) as f32).collect();
    let depth = DepthImage::new(h, w, mm).unwrap();
    let c = layout.channels();
    let spec = InputSpec {
        layout,
        img_size: (w, h),
        pixel_mean: (0..c).map(|i| 100.0 + i as f32).collect(),
        pixel_std: (0..c).map(|i| 1.0 + 0.5 * i as f32).collect(),
        size_divisibility: 32,
    };
    let input = prepare_with(Some(&rgb), Some(&depth), &spec).unwrap();
    (spec, input)
}

#[test]
#[allow(clippy::needless_range_loop)]
fn to_tensor_normalises_and_pads() {
    for layout in [InputLayout::RgbD, InputLayout::Depth] {
        let (spec, input) = synthetic_input(512, 384, layout);
        let t = input.to_tensor_with(&spec, &Device::Cpu).unwrap();
        assert_eq!(t.dims(), &[1, layout.channels(), 384, 512], "512x384 needs no padding");
        assert_eq!(input.image_size(), (384, 512));

        let (spec, input) = synthetic_input(500, 370, layout);
        let t = input.to_tensor_with(&spec, &Device::Cpu).unwrap();
        let c = layout.channels();
        assert_eq!(t.dims(), &[1, c, 384, 512], "500x370 pads to 512x384");
        assert_eq!(input.image_size(), (370, 500));
        assert_eq!(input.padded_size(32), (384, 512));
        let v = t.squeeze(0).unwrap().to_vec3::<f32>().unwrap();
        let hwc = input.hwc_uint8().unwrap();
        let bgr = input.bgr.as_ref().unwrap();
        let d = input.depth.as_ref().unwrap();
        for ch in 0..c {
            for (y, x) in [(0, 0), (369, 499), (123, 321)] {
                let raw = hwc.data[(y * 500 + x) * c + ch];
                // Channel order: B, G, R then D, D, D (RGB-D) or D, D, D.
                let expect_raw = match (layout, ch) {
                    (InputLayout::RgbD, 0..=2) => bgr.data[(y * 500 + x) * 3 + ch],
                    _ => d.data[(y * 500 + x) * 3],
                };
                assert_eq!(raw, expect_raw);
                assert_eq!(v[ch][y][x], (raw as f32 - spec.pixel_mean[ch]) / spec.pixel_std[ch]);
            }
            // Padding is 0.0 after normalisation.
            assert!(v[ch][370..].iter().all(|row| row.iter().all(|&p| p == 0.0)));
            assert!(v[ch][..370].iter().all(|row| row[500..].iter().all(|&p| p == 0.0)));
        }
        // BGR really is the reversed RGB: pixel 0 is RGB (0, 7, 14).
        assert_eq!(&bgr.data[..3], &[14, 7, 0]);
    }
}

#[test]
fn prepare_rejects_missing_parts_and_bad_specs() {
    let depth = DepthImage::new(4, 4, vec![500.0; 16]).unwrap();
    let spec = InputSpec {
        layout: InputLayout::RgbD,
        img_size: (4, 4),
        pixel_mean: vec![0.0; 6],
        pixel_std: vec![1.0; 6],
        size_divisibility: 32,
    };
    let err = prepare_with(None, Some(&depth), &spec).unwrap_err().to_string();
    assert!(err.contains("needs a colour image"), "{err}");
    let bad = InputSpec { pixel_mean: vec![0.0; 3], ..spec.clone() };
    let err = prepare_with(None, Some(&depth), &bad).unwrap_err().to_string();
    assert!(err.contains("PIXEL_MEAN has 3"), "{err}");
    let depth_spec = InputSpec { layout: InputLayout::Depth, pixel_mean: vec![0.0; 3], pixel_std: vec![1.0; 3], ..spec.clone() };
    let input = prepare_with(None, Some(&depth), &depth_spec).unwrap();
    let err = input.to_tensor_with(&spec, &Device::Cpu).unwrap_err().to_string();
    assert!(err.contains("prepared for Depth"), "{err}");
}

// ---------------------------------------------------------------------------------------------
// Input validation: each bad input gives its explanation.

fn save_png_u16(path: &Path, w: u32, h: u32, v: Vec<u16>) {
    image::ImageBuffer::<image::Luma<u16>, _>::from_raw(w, h, v).unwrap().save(path).unwrap();
}

#[test]
fn bad_inputs_give_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let p = |name: &str| tmp.path().join(name);

    // 8-bit depth PNG (values 100..147: flat depth is refused whatever its bit depth).
    image::GrayImage::from_raw(8, 6, (0..48).map(|k| 100 + k as u8).collect()).unwrap().save(p("d8.png")).unwrap();
    let e = read_depth(&p("d8.png"), DepthScale::Auto).unwrap_err();
    assert!(matches!(e, InputError::EightBitDepth { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains("d8.png") && msg.contains("8-bit depth image; expected 16-bit depth in millimetres (use --depth-scale to accept it)"), "{msg}");
    // ...accepted with an explicit factor.
    let d = read_depth(&p("d8.png"), DepthScale::Factor(10.0)).unwrap();
    assert_eq!(d.mm[0], 1000.0);

    // 16-bit depth in metres (values 0..3).
    save_png_u16(&p("metres.png"), 8, 6, (0..48).map(|k| (k % 4) as u16).collect());
    let e = read_depth(&p("metres.png"), DepthScale::Auto).unwrap_err();
    assert!(matches!(e, InputError::LooksLikeMetres { .. }), "{e}");
    assert!(e.to_string().contains("--depth-scale 1000"), "{e}");

    // Float .npy in metres, and the same accepted with --depth-scale 1000.
    let metres: Vec<f32> = (0..48).map(|k| 0.4 + 0.01 * k as f32).collect();
    std::fs::write(p("metres.npy"), write_npy_f32(&[6, 8], &metres)).unwrap();
    let e = read_depth(&p("metres.npy"), DepthScale::Auto).unwrap_err();
    assert!(matches!(e, InputError::LooksLikeMetres { .. }) && e.to_string().contains("--depth-scale 1000"), "{e}");
    let d = read_depth(&p("metres.npy"), DepthScale::Factor(1000.0)).unwrap();
    assert!((d.mm[1] - 410.0).abs() < 1e-3 && (d.height, d.width) == (6, 8));

    // uint16 .npy in mm reads like the PNG.
    let mm: Vec<u16> = (0..48).map(|k| 500 + k as u16).collect();
    std::fs::write(p("mm.npy"), write_npy_u16(&[6, 8], &mm)).unwrap();
    save_png_u16(&p("mm.png"), 8, 6, mm.clone());
    assert_eq!(read_depth(&p("mm.npy"), DepthScale::Auto).unwrap(), read_depth(&p("mm.png"), DepthScale::Auto).unwrap());

    // All-zero depth.
    save_png_u16(&p("zeros.png"), 8, 6, vec![0; 48]);
    let e = read_depth(&p("zeros.png"), DepthScale::Auto).unwrap_err();
    assert!(matches!(e, InputError::AllInvalid { .. }) && e.to_string().contains("no valid pixel"), "{e}");

    // NaN / inf in a .npy: error naming the count, or zeros when asked.
    let mut v: Vec<f32> = (0..48).map(|k| 800.0 + 10.0 * k as f32).collect();
    v[3] = f32::NAN;
    v[7] = f32::NAN;
    v[9] = f32::INFINITY;
    std::fs::write(p("nan.npy"), write_npy_f32(&[6, 8], &v)).unwrap();
    let e = read_depth(&p("nan.npy"), DepthScale::Auto).unwrap_err();
    assert!(matches!(e, InputError::NonFinite { count: 3, .. }), "{e}");
    assert!(e.to_string().contains("3 depth values are NaN or infinite"), "{e}");
    let d = read_depth_with(&p("nan.npy"), &DepthOptions { non_finite_as_invalid: true, ..Default::default() }).unwrap();
    assert_eq!((d.mm[3], d.mm[7], d.mm[9], d.mm[0]), (0.0, 0.0, 0.0, 800.0));

    // Corrupt PNG bytes (a valid signature, then garbage) and a truncated .npy.
    let mut good = Vec::new();
    image::GrayImage::from_raw(8, 6, vec![1u8; 48]).unwrap().write_to(&mut std::io::Cursor::new(&mut good), image::ImageFormat::Png).unwrap();
    let mut bad = good[..good.len() / 2].to_vec();
    bad.extend_from_slice(b"garbage");
    std::fs::write(p("corrupt.png"), &bad).unwrap();
    for e in [read_rgb(&p("corrupt.png")).unwrap_err(), read_depth(&p("corrupt.png"), DepthScale::Auto).unwrap_err()] {
        assert!(matches!(e, InputError::Decode { .. }) && e.to_string().contains("corrupt.png"), "{e}");
    }
    let npy = write_npy_f32(&[6, 8], &[800.0; 48]);
    std::fs::write(p("short.npy"), &npy[..npy.len() - 10]).unwrap();
    let e = read_depth(&p("short.npy"), DepthScale::Auto).unwrap_err();
    assert!(matches!(e, InputError::Decode { .. }) && e.to_string().contains("short.npy"), "{e}");

    // --depth-scale values.
    assert_eq!("auto".parse::<DepthScale>(), Ok(DepthScale::Auto));
    assert_eq!("1000".parse::<DepthScale>(), Ok(DepthScale::Factor(1000.0)));
    assert!("-1".parse::<DepthScale>().is_err() && "furlong".parse::<DepthScale>().is_err());
    // Units by name: metres, centimetres, UOAIS-Sim's 0.1 mm.
    assert_eq!("metres".parse::<DepthScale>(), Ok(DepthScale::Factor(1000.0)));
    assert_eq!("M".parse::<DepthScale>(), Ok(DepthScale::Factor(1000.0)));
    assert_eq!("0.1mm".parse::<DepthScale>(), Ok(DepthScale::Factor(0.1)));

    // Missing file.
    for e in [read_rgb(&p("nope.png")).unwrap_err(), read_depth(&p("nope.png"), DepthScale::Auto).unwrap_err()] {
        assert!(matches!(e, InputError::Io { .. }) && e.to_string().contains("nope.png"), "{e}");
    }

    // Mismatched sizes.
    image::RgbImage::from_raw(10, 6, vec![9u8; 180]).unwrap().save(p("rgb.png")).unwrap();
    let rgb = read_rgb(&p("rgb.png")).unwrap();
    let depth = read_depth(&p("mm.png"), DepthScale::Auto).unwrap();
    let e = check_pair(&p("rgb.png"), &rgb, &p("mm.png"), &depth).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("rgb.png") && msg.contains("10x6") && msg.contains("mm.png") && msg.contains("8x6"), "{msg}");

    // Colour conversions: RGBA drops alpha, grey is replicated; a colour image is no depth.
    image::RgbaImage::from_raw(2, 1, vec![1, 2, 3, 4, 5, 6, 7, 8]).unwrap().save(p("rgba.png")).unwrap();
    assert_eq!(read_rgb(&p("rgba.png")).unwrap().rgb, vec![1, 2, 3, 5, 6, 7]);
    image::GrayImage::from_raw(2, 1, vec![10, 20]).unwrap().save(p("grey.png")).unwrap();
    assert_eq!(read_rgb(&p("grey.png")).unwrap().rgb, vec![10, 10, 10, 20, 20, 20]);
    let e = read_depth(&p("rgb.png"), DepthScale::Auto).unwrap_err();
    assert!(matches!(e, InputError::Unsupported { .. }) && e.to_string().contains("single-channel 16-bit"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Depth plausibility: statistics of the valid values decide whether a map can be millimetres.

use uoais::preprocess::plausibility::{DepthStats, MAX_MODE_FRACTION, MIN_IN_RANGE_FRACTION};

/// Every real depth frame the repository holds (the OSD sample, the fixtures) passes, with
/// margin to each limit.
#[test]
fn real_depth_frames_pass_the_plausibility_check() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files: Vec<PathBuf> = std::fs::read_dir(root.join("assets/osd_sample/disparity")).unwrap().map(|e| e.unwrap().path()).collect();
    files.push(test_fixture_dir("tiny_rgbd").join("depth.png"));
    files.push(test_fixture_dir("tiny_depth").join("depth.png"));
    for e in std::fs::read_dir(test_fixture_dir("preprocess")).unwrap() {
        let p = e.unwrap().path();
        if p.file_name().unwrap().to_str().unwrap().ends_with("_mm.png") {
            files.push(p);
        }
    }
    files.sort();
    assert!(files.len() >= 7, "{files:?}");
    for f in &files {
        let d = read_depth(f, DepthScale::Auto).unwrap_or_else(|e| panic!("{e}"));
        let s = DepthStats::of(&d.mm, d.height, d.width).unwrap();
        println!("{}: {s}", f.display());
        assert!(s.in_range_fraction() > 3.0 * MIN_IN_RANGE_FRACTION, "{}: {s}", f.display());
        assert!(s.mode_fraction() < MAX_MODE_FRACTION / 3.0, "{}: {s}", f.display());
        assert!(s.dynamic_range() > 100.0, "{}: {s}", f.display());
    }
}

/// A map that cannot be millimetre depth: the error names the file, the problem, the
/// statistics and the fix; `accept_implausible` reads it anyway.
#[test]
fn implausible_depth_is_refused_with_statistics() {
    let tmp = tempfile::tempdir().unwrap();
    let p = |name: &str| tmp.path().join(name);
    let (w, h) = (40u32, 30u32);
    let ramp = |lo: f32, hi: f32| -> Vec<f32> { (0..w * h).map(|i| lo + (hi - lo) * (i % w) as f32 / (w - 1) as f32).collect() };
    let u16s = |v: &[f32]| -> Vec<u16> { v.iter().map(|&x| x as u16).collect() };
    let refused = |name: &str, needles: &[&str]| {
        let e = read_depth(&p(name), DepthScale::Auto).unwrap_err();
        assert!(matches!(e, InputError::ImplausibleDepth { .. }), "{name}: {e}");
        let msg = e.to_string();
        for n in [name, "Statistics:", "--accept-depth", "[250, 1500] mm"].iter().chain(needles) {
            assert!(msg.contains(n), "{name}: message lacks {n:?}: {msg}");
        }
        let opts = DepthOptions { accept_implausible: true, ..Default::default() };
        assert!(read_depth_with(&p(name), &opts).is_ok(), "{name}: --accept-depth reads it");
        msg
    };

    // 0.1 mm units: a 600..1400 mm scene stored ×10.
    save_png_u16(&p("tenth_mm.png"), w, h, u16s(&ramp(6000.0, 14000.0)));
    refused("tenth_mm.png", &["only 0.0% of the valid pixels lie within", "0.1 mm units", "--depth-scale 0.1 "]);
    let d = read_depth(&p("tenth_mm.png"), DepthScale::Factor(0.1)).unwrap();
    assert!((d.mm[0] - 600.0).abs() < 1e-3);

    // Every pixel 65535.
    save_png_u16(&p("all65535.png"), w, h, vec![65535; (w * h) as usize]);
    refused("all65535.png", &["flat", "100.0% of the valid pixels hold the single value 65535", "no measurement"]);

    // Flat depth at a plausible distance, and depth that barely varies (800..803 mm).
    save_png_u16(&p("flat.png"), w, h, vec![800; (w * h) as usize]);
    refused("flat.png", &["flat", "single value 800"]);
    save_png_u16(&p("noise.png"), w, h, u16s(&ramp(800.0, 803.99)));
    refused("noise.png", &["flat", "98% of the valid values lie within 3 mm"]);

    // Disparity in pixels (10..200) as float .npy.
    std::fs::write(p("disparity.npy"), write_npy_f32(&[h as usize, w as usize], &ramp(10.0, 200.0))).unwrap();
    refused("disparity.npy", &["only 0.0% of the valid pixels", "disparity", "focal length"]);
    // Centimetres (60..140): the fix names the factor.
    std::fs::write(p("cm.npy"), write_npy_f32(&[h as usize, w as usize], &ramp(60.0, 140.0))).unwrap();
    refused("cm.npy", &["centimetres", "--depth-scale 10 "]);

    // Mostly beyond range after an explicit (wrong) factor: the check runs on the scaled values.
    save_png_u16(&p("mm.png"), w, h, u16s(&ramp(600.0, 1400.0)));
    let e = read_depth(&p("mm.png"), DepthScale::Factor(10.0)).unwrap_err();
    assert!(matches!(e, InputError::ImplausibleDepth { .. }) && e.to_string().contains("--depth-scale 1 "), "{e}");
    assert!(read_depth(&p("mm.png"), DepthScale::Auto).is_ok());

    // A 16-bit single-channel image is no colour image.
    let e = read_rgb(&p("mm.png")).unwrap_err();
    assert!(matches!(e, InputError::DepthAsColour { .. }), "{e}");
    assert!(e.to_string().contains("mm.png") && e.to_string().contains("16-bit single-channel"), "{e}");
}
