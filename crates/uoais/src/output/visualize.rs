//! The visualisation PNG: input colour | colour-mapped depth | predictions, side by side.
//!
//! The prediction panel follows the reference's `visualize_pred_amoda_occ` (FEATURES.md §3):
//! amodal masks filled with a per-instance colour (alpha 0.8, largest first, white edge), pixels
//! where amodal masks overlap — the hidden parts — tinted red (alpha 0.5 per covering instance),
//! then contours: red for occluded instances, white for the others, about 5 pt (7 px) wide.
//! Anti-aliasing is not reproduced.

use super::legend;
use crate::preprocess::depth::normalize_depth_mm;
use crate::preprocess::{DepthImage, ImageU8};
use crate::structures::{AmodalInstances, BitMask};
use crate::util::atomic::write_atomic;
use anyhow::{bail, Result};
use image::{GrayImage, ImageEncoder, RgbImage};
use std::path::Path;

const FILL_ALPHA: f32 = 0.8;
const OVERLAP_ALPHA: f32 = 0.5;
/// 5 pt at matplotlib's 100 dpi ≈ 7 px: a disk of radius 3 around each contour pixel.
const LINE_RADIUS: i64 = 3;
const WHITE: [f32; 3] = [255.0, 255.0, 255.0];
const RED: [f32; 3] = [255.0, 0.0, 0.0];

/// The reference's colour from the box, in RGB (it writes (x1/W, y1/H, s) into a BGR buffer).
fn instance_colour(b: [f32; 4], (h, w): (usize, usize)) -> [f32; 3] {
    let r = b[2].min(b[3]) / b[2].max(b[3]).max(f32::MIN_POSITIVE);
    let mut s = (r - 0.5) / 0.5;
    if s < 0.0 {
        s += 1.0;
    }
    s /= 3.0;
    [s, b[1] / h as f32, b[0] / w as f32].map(|c| 255.0 * c.clamp(0.0, 1.0))
}

/// Pixels within LINE_RADIUS of a mask pixel that touches the background (or the image edge).
fn contour_band(m: &BitMask) -> BitMask {
    let (h, w) = m.size();
    let mut band = BitMask::new(h, w);
    for (y, x) in m.ones() {
        let edge = y == 0 || x == 0 || y + 1 == h || x + 1 == w
            || !m.get(y - 1, x) || !m.get(y + 1, x) || !m.get(y, x - 1) || !m.get(y, x + 1);
        if !edge {
            continue;
        }
        for dy in -LINE_RADIUS..=LINE_RADIUS {
            for dx in -LINE_RADIUS..=LINE_RADIUS {
                let (yy, xx) = (y as i64 + dy, x as i64 + dx);
                let inside = yy >= 0 && xx >= 0 && (yy as usize) < h && (xx as usize) < w;
                if inside && dx * dx + dy * dy <= LINE_RADIUS * LINE_RADIUS + 1 {
                    band.set(yy as usize, xx as usize, true);
                }
            }
        }
    }
    band
}

fn blend(px: &mut [f32; 3], c: [f32; 3], alpha: f32) {
    for k in 0..3 {
        px[k] = (1.0 - alpha) * px[k] + alpha * c[k];
    }
}

/// The prediction panel on top of the colour image.
pub fn draw_predictions(rgb: &RgbImage, inst: &AmodalInstances) -> Result<RgbImage> {
    let (h, w) = inst.image_size;
    if (rgb.height() as usize, rgb.width() as usize) != (h, w) {
        bail!("colour image is {}x{}, the predictions are {w}x{h}", rgb.width(), rgb.height());
    }
    let mut canvas: Vec<[f32; 3]> = rgb.pixels().map(|p| p.0.map(f32::from)).collect();
    let paint = |canvas: &mut Vec<[f32; 3]>, m: &BitMask, c: [f32; 3], alpha: f32| {
        for (y, x) in m.ones() {
            blend(&mut canvas[y * w + x], c, alpha);
        }
    };
    let bands: Vec<BitMask> = inst.amodal_masks.iter().map(contour_band).collect();

    let mut by_area: Vec<usize> = (0..inst.len()).collect();
    by_area.sort_by_key(|&i| std::cmp::Reverse(inst.amodal_masks[i].count()));
    for &i in &by_area {
        paint(&mut canvas, &inst.amodal_masks[i], instance_colour(inst.boxes[i], (h, w)), FILL_ALPHA);
        paint(&mut canvas, &bands[i], WHITE, 1.0);
    }

    let mut cover = vec![0u16; h * w];
    for m in &inst.amodal_masks {
        for (y, x) in m.ones() {
            cover[y * w + x] += 1;
        }
    }
    for m in &inst.amodal_masks {
        for (y, x) in m.ones().filter(|&(y, x)| cover[y * w + x] >= 2) {
            blend(&mut canvas[y * w + x], RED, OVERLAP_ALPHA);
        }
    }

    for occluded_pass in [true, false] {
        for i in (0..inst.len()).filter(|&i| inst.occluded[i] == occluded_pass) {
            paint(&mut canvas, &bands[i], if occluded_pass { RED } else { WHITE }, 1.0);
        }
    }
    let bytes = canvas.iter().flat_map(|p| p.map(|v| v.round().clamp(0.0, 255.0) as u8)).collect();
    RgbImage::from_raw(w as u32, h as u32, bytes).ok_or_else(|| anyhow::anyhow!("internal: canvas size"))
}

/// A jet-like colour map of an 8-bit depth image (near = blue, far = red).
pub fn colorize_depth(depth: &GrayImage) -> RgbImage {
    RgbImage::from_fn(depth.width(), depth.height(), |x, y| {
        let t = f32::from(depth.get_pixel(x, y).0[0]) / 255.0;
        let ch = |centre: f32| (1.5 - (4.0 * t - centre).abs()).clamp(0.0, 1.0);
        image::Rgb([ch(3.0), ch(2.0), ch(1.0)].map(|c| (255.0 * c).round() as u8))
    })
}

/// colour | depth | predictions (each `W×H`, the instances labelled with their JSON index and
/// score) above a legend strip: one `3W×(H + LEGEND_HEIGHT)` image.
pub fn render(rgb: &RgbImage, depth: &GrayImage, inst: &AmodalInstances) -> Result<RgbImage> {
    if depth.dimensions() != rgb.dimensions() {
        bail!("depth image is {:?} but colour image is {:?}", depth.dimensions(), rgb.dimensions());
    }
    let mut predictions = draw_predictions(rgb, inst)?;
    legend::draw_instance_labels(&mut predictions, inst);
    let panels = [rgb.clone(), colorize_depth(depth), predictions];
    let (w, h) = rgb.dimensions();
    let mut out = RgbImage::new(3 * w, h + legend::LEGEND_HEIGHT);
    for (k, p) in panels.iter().enumerate() {
        image::imageops::replace(&mut out, p, i64::from(k as u32 * w), 0);
    }
    image::imageops::replace(&mut out, &legend::legend_strip(3 * w), 0, i64::from(h));
    Ok(out)
}

/// Renders and writes the PNG atomically.
pub fn write_png(path: &Path, rgb: &RgbImage, depth: &GrayImage, inst: &AmodalInstances) -> Result<()> {
    write_png_with_graph(path, rgb, depth, inst, None)
}

/// [`write_png`], with the occlusion graph drawn on the prediction panel when given
/// ([`draw_occlusion_graph`]).
pub fn write_png_with_graph(path: &Path, rgb: &RgbImage, depth: &GrayImage, inst: &AmodalInstances, graph: Option<&crate::scene::graph::OcclusionGraph>) -> Result<()> {
    let mut img = render(rgb, depth, inst)?;
    if let Some(g) = graph {
        overlay_occlusion_graph(&mut img, inst, g);
    }
    write_png_image(path, &img)
}

/// Draws the occlusion graph on the prediction panel (the right third) of a rendered
/// visualisation.
pub fn overlay_occlusion_graph(img: &mut RgbImage, inst: &AmodalInstances, graph: &crate::scene::graph::OcclusionGraph) {
    let w = img.width() / 3;
    let mut panel = image::imageops::crop_imm(img, 2 * w, 0, w, img.height()).to_image();
    draw_occlusion_graph(&mut panel, inst, graph);
    image::imageops::replace(img, &panel, i64::from(2 * w), 0);
}

/// Writes an already rendered visualisation as PNG, atomically.
pub fn write_png_image(path: &Path, img: &RgbImage) -> Result<()> {
    write_atomic(path, &encode_png(img)?)
}

/// `img` as PNG file bytes (what [`write_png`] writes).
pub fn encode_png(img: &RgbImage) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    image::codecs::png::PngEncoder::new(&mut bytes).write_image(
        img.as_raw(),
        img.width(),
        img.height(),
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(bytes)
}

/// Colour and normalised grey depth panels at the input resolution (`uoais infer
/// --original-size`); either may be missing, not both.
pub fn original_panels(rgb: Option<&crate::preprocess::RgbImage>, depth: Option<&DepthImage>) -> Result<(RgbImage, GrayImage)> {
    let depth = depth.map(|d| first_channel(&normalize_depth_mm(d))).transpose()?;
    let rgb = match (rgb, &depth) {
        (Some(r), _) => RgbImage::from_raw(r.width as u32, r.height as u32, r.rgb.clone()).ok_or_else(|| anyhow::anyhow!("colour image buffer"))?,
        (None, Some(d)) => grey_to_rgb(d),
        (None, None) => bail!("no colour or depth image"),
    };
    let depth = depth.unwrap_or_else(|| GrayImage::new(rgb.width(), rgb.height()));
    Ok((rgb, depth))
}

/// `img` (H×W×3, channels already in R, G, B order) as an `image` buffer.
pub fn rgb_buffer(img: &ImageU8) -> Result<RgbImage> {
    RgbImage::from_raw(img.width as u32, img.height as u32, img.data.clone()).ok_or_else(|| anyhow::anyhow!("colour image buffer"))
}

/// The first channel of `img` as a grey image.
pub fn first_channel(img: &ImageU8) -> Result<GrayImage> {
    let data = img.data.iter().step_by(img.channels.max(1)).copied().collect();
    GrayImage::from_raw(img.width as u32, img.height as u32, data).ok_or_else(|| anyhow::anyhow!("depth image buffer"))
}

/// A grey image replicated to three channels.
pub fn grey_to_rgb(g: &GrayImage) -> RgbImage {
    RgbImage::from_fn(g.width(), g.height(), |x, y| {
        let v = g.get_pixel(x, y).0[0];
        image::Rgb([v, v, v])
    })
}

// ---- occlusion graph and removal plans ----------------------------------------------------

fn put(img: &mut RgbImage, x: i64, y: i64, c: image::Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// A line `width` pixels thick from `a` to `b` (image coordinates).
fn line(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], width: i64, c: image::Rgb<u8>) {
    let steps = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil() as i64).max(1);
    for s in 0..=steps {
        let t = s as f64 / steps as f64;
        let (x, y) = ((a[0] + t * (b[0] - a[0])).round() as i64, (a[1] + t * (b[1] - a[1])).round() as i64);
        for dy in -(width / 2)..=(width / 2) {
            for dx in -(width / 2)..=(width / 2) {
                put(img, x + dx, y + dy, c);
            }
        }
    }
}

/// An arrow from `a` to `b` whose head ends `inset` pixels before `b`.
fn arrow(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], inset: f64, c: image::Rgb<u8>) {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len = (dx * dx + dy * dy).sqrt();
    if len < 1.0 {
        return;
    }
    let (ux, uy) = (dx / len, dy / len);
    let tip = [b[0] - ux * inset.min(len / 2.0), b[1] - uy * inset.min(len / 2.0)];
    line(img, a, tip, 3, c);
    let head = 12.0;
    for side in [-1.0, 1.0] {
        let (cs, sn) = (0.5f64.cos(), side * 0.5f64.sin());
        let (hx, hy) = (-(ux * cs - uy * sn), -(ux * sn + uy * cs));
        line(img, tip, [tip[0] + head * hx, tip[1] + head * hy], 3, c);
    }
}

/// A number in a filled box centred at `at`.
fn label(img: &mut RgbImage, at: [f64; 2], text: &str, fg: image::Rgb<u8>, bg: image::Rgb<u8>) {
    let scale = 3;
    let w = crate::util::pixel_font::advance(scale) as i64 * text.chars().count() as i64 + 4;
    let h = 5 * scale as i64 + 6;
    let (x0, y0) = (at[0].round() as i64 - w / 2, at[1].round() as i64 - h / 2);
    for y in y0..y0 + h {
        for x in x0..x0 + w {
            put(img, x, y, bg);
        }
    }
    if x0 + 3 >= 0 && y0 + 3 >= 0 {
        crate::util::pixel_font::draw_text(img, (x0 + 3) as u32, (y0 + 3) as u32, text, scale, fg);
    }
}

/// Draws the occlusion graph over a prediction panel: an arrow from each occluder's visible
/// centroid to its occludee's (yellow; cycle-broken edges grey) and each instance's layer number
/// (0 = nothing in front) at its visible centroid.
pub fn draw_occlusion_graph(panel: &mut RgbImage, inst: &AmodalInstances, graph: &crate::scene::graph::OcclusionGraph) {
    let places = crate::scene::plan::InstancePlaces::from_instances(inst);
    for e in &graph.edges {
        let (Some(a), Some(b)) = (places.visible_centroids.get(e.occluder), places.visible_centroids.get(e.occludee)) else { continue };
        let c = if e.cycle_broken { image::Rgb([150, 150, 150]) } else { image::Rgb([255, 220, 0]) };
        arrow(panel, *a, *b, 14.0, c);
    }
    for (i, &l) in graph.layers.iter().enumerate() {
        if let Some(&p) = places.visible_centroids.get(i) {
            if p[0].is_finite() {
                label(panel, p, &l.to_string(), image::Rgb([0, 0, 0]), image::Rgb([255, 255, 255]));
            }
        }
    }
}

/// The removal plan on the colour image: the target's amodal contour in green, each object to
/// remove with its position in the order (1, 2, …) on its visible centroid and its contour in red.
pub fn draw_plan(rgb: &RgbImage, inst: &AmodalInstances, plan: &crate::scene::plan::RetrievalPlan) -> Result<RgbImage> {
    let (h, w) = inst.image_size;
    if (rgb.height() as usize, rgb.width() as usize) != (h, w) {
        bail!("colour image is {}x{}, the predictions are {w}x{h}", rgb.width(), rgb.height());
    }
    let mut img = rgb.clone();
    let places = crate::scene::plan::InstancePlaces::from_instances(inst);
    let paint = |img: &mut RgbImage, m: &BitMask, c: [f32; 3], alpha: f32| {
        for (y, x) in m.ones() {
            let p = img.get_pixel_mut(x as u32, y as u32);
            let mut f = p.0.map(f32::from);
            blend(&mut f, c, alpha);
            p.0 = f.map(|v| v.round().clamp(0.0, 255.0) as u8);
        }
    };
    if let Some(t) = inst.amodal_masks.get(plan.target) {
        paint(&mut img, t, [0.0, 255.0, 0.0], 0.35);
        paint(&mut img, &contour_band(t), [0.0, 200.0, 0.0], 1.0);
    }
    for s in &plan.steps {
        if let Some(m) = inst.visible_masks.get(s.instance) {
            paint(&mut img, &contour_band(m), RED, 1.0);
        }
    }
    for s in &plan.steps {
        if let Some(&p) = places.visible_centroids.get(s.instance) {
            label(&mut img, p, &s.order.to_string(), image::Rgb([255, 255, 255]), image::Rgb([200, 0, 0]));
        }
    }
    Ok(img)
}

