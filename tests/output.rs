//! Output files: the prediction JSON round-trips (RLE decodes to the same masks) with the agreed
//! key names, and the visualisation PNG is written with the expected layout.

mod common;
use common::schema as schema_common;

use anyhow::Result;
use image::{GrayImage, RgbImage};
use uoais::output::{read_json, to_instances, write_json, write_png};
use uoais::postprocess::{postprocess, AmodalInstances, RawDetections};
use uoais_dev::fixture::{test_fixture_dir, Fixture};

fn fixture_instances(fx: &Fixture) -> Result<AmodalInstances> {
    let rows = |n: &str| -> Result<Vec<Vec<f32>>> { Ok(fx.get(n)?.to_vec2::<f32>()?) };
    let flat = |n: &str| -> Result<Vec<f32>> { Ok(fx.get(n)?.flatten_all()?.to_vec1::<f32>()?) };
    let raw = RawDetections {
        image_size: (480, 640),
        boxes: rows("det.boxes")?.into_iter().map(|r| [r[0], r[1], r[2], r[3]]).collect(),
        scores: flat("det.scores")?,
        classes: fx.get("det.classes")?.to_vec1::<i64>()?,
        mask_size: 28,
        visible_probs: flat("mask.visible.probs")?,
        amodal_probs: flat("mask.amodal.probs")?,
        occlusion_probs: Some(rows("mask.occlusion.probs")?.into_iter().map(|r| [r[0], r[1]]).collect()),
    };
    postprocess(&raw, (480, 640))
}

#[test]
fn json_round_trips_with_the_agreed_keys() -> Result<()> {
    let fx = Fixture::open(&test_fixture_dir("tiny_rgbd"))?;
    let inst = fixture_instances(&fx)?;
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("sub/frame_0001.json");
    write_json(&path, "frame_0001.png", &inst)?;
    schema_common::assert_valid_predictions(&path);

    let value: serde_json::Value = serde_json::from_slice(&std::fs::read(&path)?)?;
    let obj = value.as_object().expect("object");
    let mut keys: Vec<&str> = obj.keys().map(String::as_str).collect();
    keys.sort();
    assert_eq!(keys, ["height", "image", "instances", "width"]);
    assert_eq!(value["image"], "frame_0001.png");
    assert_eq!((value["height"].as_u64(), value["width"].as_u64()), (Some(480), Some(640)));
    let first = value["instances"][0].as_object().expect("instance object");
    let mut keys: Vec<&str> = first.keys().map(String::as_str).collect();
    keys.sort();
    assert_eq!(
        keys,
        ["amodal_mask", "box", "invisible_mask", "occluded", "occlusion_score", "score", "visible_mask"]
    );
    assert_eq!(value["instances"][0]["visible_mask"]["size"], serde_json::json!([480, 640]));
    assert!(value["instances"][0]["amodal_mask"]["counts"].is_string());

    let back = to_instances(&read_json(&path)?)?;
    assert_eq!(back, inst, "decoded instances differ from the written ones");
    println!("{} instances round-tripped through {}", back.len(), path.display());

    std::fs::write(dir.path().join("bad.json"), b"{\"image\": 3")?;
    assert!(read_json(&dir.path().join("bad.json")).is_err());
    assert!(read_json(&dir.path().join("missing.json")).is_err());
    Ok(())
}

#[test]
fn png_has_three_panels_and_the_occlusion_colours() -> Result<()> {
    let fx = Fixture::open(&test_fixture_dir("tiny_rgbd"))?;
    let inst = fixture_instances(&fx)?;
    let rgb = image::open(fx.path("rgb.png"))?.to_rgb8();
    let depth3 = fx.get("input.depth_normalized_uint8")?.flatten_all()?.to_vec1::<u8>()?;
    let depth = GrayImage::from_raw(640, 480, depth3.chunks(3).map(|p| p[0]).collect()).expect("depth size");
    let dir = tempfile::tempdir()?;
    let path = match std::env::var_os("UOAIS_KEEP_VIS") {
        Some(p) => std::path::PathBuf::from(p),
        None => dir.path().join("vis.png"),
    };
    write_png(&path, &rgb, &depth, &inst)?;

    let png = image::open(&path)?.to_rgb8();
    assert_eq!(png.dimensions(), (3 * 640, 480 + uoais::output::legend::LEGEND_HEIGHT), "three panels above the legend");
    let panel = |k: u32| image::imageops::crop_imm(&png, k * 640, 0, 640, 480).to_image();
    assert_eq!(panel(0), rgb, "left panel is the colour input");
    let count = |img: &RgbImage, c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
    let pred = panel(2);
    let (red, white) = (count(&pred, [255, 0, 0]), count(&pred, [255, 255, 255]));
    println!("prediction panel: {red} red contour pixels, {white} white contour pixels");
    assert!(inst.occluded.iter().any(|&o| o) && red > 100, "occluded instances need red borders");
    assert!(inst.occluded.iter().any(|&o| !o) && white > 100, "other instances have white borders");
    assert!(panel(1) != panel(0), "middle panel is the colour-mapped depth");

    let small = RgbImage::new(320, 240);
    assert!(write_png(&dir.path().join("x.png"), &small, &depth, &inst).is_err());
    Ok(())
}

#[test]
fn instances_are_labelled_and_a_legend_explains_the_colours() -> Result<()> {
    use uoais::output::legend::{instance_label, LEGEND_HEIGHT};
    let fx = Fixture::open(&test_fixture_dir("tiny_rgbd"))?;
    let inst = fixture_instances(&fx)?;
    let rgb = image::open(fx.path("rgb.png"))?.to_rgb8();
    let depth = GrayImage::from_pixel(640, 480, image::Luma([128]));
    let img = uoais::output::render(&rgb, &depth, &inst)?;
    let (w, h) = (640u32, 480u32);
    // Legend: white text and the red border swatch on the dark strip.
    let strip = image::imageops::crop_imm(&img, 0, h, 3 * w, LEGEND_HEIGHT).to_image();
    let count = |im: &RgbImage, c: [u8; 3]| im.pixels().filter(|p| p.0 == c).count();
    assert!(count(&strip, [255, 255, 255]) > 200 && count(&strip, [255, 0, 0]) > 20, "legend text and swatches");
    // Every instance's label box (white, with black digits) sits at its visible mask's top-left.
    let pred = image::imageops::crop_imm(&img, 2 * w, 0, w, h).to_image();
    let (bw, bh) = (8 * instance_label(&inst, 0).chars().count() as u32 + 6, 16);
    for i in 0..inst.len().min(3) {
        let (x0, y0) = inst.visible_masks[i].ones().fold((u32::MAX, u32::MAX), |(ax, ay), (y, x)| (ax.min(x as u32), ay.min(y as u32)));
        let (x0, y0) = (x0.min(w - bw), y0.min(h - bh));
        let label = image::imageops::crop_imm(&pred, x0, y0, bw, bh).to_image();
        assert!(count(&label, [0, 0, 0]) >= 20, "instance {i}: no label text at ({x0}, {y0})");
    }
    Ok(())
}

#[test]
fn synthetic_scene_follows_the_colour_convention() -> Result<()> {
    use uoais::postprocess::BitMask;
    let (h, w) = (120, 160);
    let rect = |x0: usize, y0: usize, x1: usize, y1: usize| {
        let mut m = BitMask::new(h, w);
        for y in y0..y1 {
            for x in x0..x1 {
                m.set(y, x, true);
            }
        }
        m
    };
    // Front object (not occluded) and a larger one behind it whose amodal mask overlaps it.
    let front = rect(20, 30, 70, 100);
    let back = rect(50, 20, 140, 90);
    let back_visible = back.and(&front.xor(&rect(0, 0, w, h))?)?;
    let inst = AmodalInstances {
        image_size: (h, w),
        boxes: vec![[20.0, 30.0, 70.0, 100.0], [50.0, 20.0, 140.0, 90.0]],
        scores: vec![0.9, 0.8],
        classes: vec![0, 0],
        occluded: vec![false, true],
        occlusion_scores: vec![0.9, 0.95],
        visible_masks: vec![front.clone(), back_visible.clone()],
        amodal_masks: vec![front.clone(), back.clone()],
        invisible_masks: vec![BitMask::new(h, w), back.xor(&back_visible)?],
    };
    let grey = RgbImage::from_pixel(w as u32, h as u32, image::Rgb([100, 100, 100]));
    let depth = GrayImage::from_fn(w as u32, h as u32, |x, _| image::Luma([(x * 255 / w as u32) as u8]));
    let dir = tempfile::tempdir()?;
    let path = match std::env::var_os("UOAIS_KEEP_SYNTH_VIS") {
        Some(p) => std::path::PathBuf::from(p),
        None => dir.path().join("synth.png"),
    };
    write_png(&path, &grey, &depth, &inst)?;
    let png = image::open(&path)?.to_rgb8();
    let at = |x: usize, y: usize| png.get_pixel((2 * w + x) as u32, y as u32).0;

    // Inside the front object only: 0.2·grey + 0.8·colour, colour = (s, y1/H, x1/W) in RGB,
    // s from min(x2, y2)/max(x2, y2) = 70/100 → (0.7−0.5)/0.5/3.
    let s = (0.7f32 - 0.5) / 0.5 / 3.0;
    let expect = [s, 30.0 / h as f32, 20.0 / w as f32].map(|c| (0.2 * 100.0 + 0.8 * 255.0 * c).round() as u8);
    assert_eq!(at(35, 60), expect, "front-only pixel");
    // Overlap (hidden part of the back object): strongly red.
    let p = at(60, 60);
    assert!(p[0] > 180 && p[1] < 80 && p[2] < 80, "overlap pixel {p:?} is not red");
    // Borders: the occluded back object red, the front object white.
    assert_eq!(at(139, 50), [255, 0, 0], "occluded instance border");
    assert_eq!(at(20, 90), [255, 255, 255], "non-occluded instance border");
    // Background untouched.
    assert_eq!(at(5, 5), [100, 100, 100]);
    Ok(())
}
