//! Writes metric cases out as an OSD-Amodal folder plus saved predictions, so the dataset path
//! (`uoais eval --dataset osd --predictions`) can be checked against `eval-cases` and timed.

use super::cases::Case;
use uoais::eval::image::PredInstance;
use uoais::structures::bin_mask::BinMask;
use uoais::output::predictions::{encode_mask, prediction_path, ImagePredictions, InstancePrediction};
use anyhow::{Context, Result};
use image::{ImageBuffer, Luma, Rgb};
use std::path::Path;

fn save_mask(m: &BinMask, path: &Path) -> Result<()> {
    let full: Vec<u8> = m.to_full().into_iter().map(|v| v * 255).collect();
    let img: ImageBuffer<Luma<u8>, Vec<u8>> = ImageBuffer::from_raw(m.width as u32, m.height as u32, full).context("mask buffer")?;
    save_png(&img.into(), path)
}

/// PNG-encodes in memory and writes atomically.
fn save_png(img: &image::DynamicImage, path: &Path) -> Result<()> {
    let mut bytes = std::io::Cursor::new(Vec::new());
    img.write_to(&mut bytes, image::ImageFormat::Png).with_context(|| format!("cannot encode {}", path.display()))?;
    uoais::util::atomic::write_atomic(path, bytes.get_ref())
}

/// The occlusion class a saved prediction must carry to reproduce the case (the official
/// fallback rule where the case gives none).
fn class_of(p: &PredInstance) -> bool {
    p.occluded.unwrap_or_else(|| p.amodal.xor(&p.visible).count() as f64 / p.amodal.count() as f64 >= 0.05)
}

/// Writes `cases` (each `repeat` times, as `<case>` or `<case>r<k>`) below `root` in the OSD
/// layout, and their predictions below `pred_dir`. Returns the image names in order.
pub fn write_osd_layout(cases: &[Case], repeat: usize, root: &Path, pred_dir: &Path) -> Result<Vec<String>> {
    for d in ["image_color", "disparity", "annotation", "amodal_annotation", "occlusion_annotation"] {
        std::fs::create_dir_all(root.join(d)).with_context(|| format!("cannot create {}", root.join(d).display()))?;
    }
    let mut names = Vec::new();
    for r in 0..repeat {
        for c in cases {
            let name = if repeat == 1 { c.name.clone() } else { format!("{}r{r:03}", c.name) };
            let (h, w) = (c.gt.height as u32, c.gt.width as u32);
            let png = |dir: &str, file: String| root.join(dir).join(file);
            save_png(&ImageBuffer::<Rgb<u8>, Vec<u8>>::new(w, h).into(), &png("image_color", format!("{name}.png")))?;
            save_png(&ImageBuffer::<Luma<u16>, Vec<u16>>::new(w, h).into(), &png("disparity", format!("{name}.png")))?;
            let labels = &c.gt.visible.labels;
            if labels.iter().any(|&l| l > 255) {
                let v: Vec<u16> = labels.iter().map(|&l| l as u16).collect();
                save_png(&ImageBuffer::<Luma<u16>, Vec<u16>>::from_raw(w, h, v).context("label buffer")?.into(), &png("annotation", format!("{name}.png")))?;
            } else {
                let v: Vec<u8> = labels.iter().map(|&l| l as u8).collect();
                save_png(&ImageBuffer::<Luma<u8>, Vec<u8>>::from_raw(w, h, v).context("label buffer")?.into(), &png("annotation", format!("{name}.png")))?;
            }
            for (id, m) in &c.gt.amodal {
                save_mask(m, &png("amodal_annotation", format!("{name}_{id}.png")))?;
            }
            for (id, m) in &c.gt.occluded {
                save_mask(m, &png("occlusion_annotation", format!("{name}_{id}.png")))?;
            }
            let instances = c
                .pred
                .instances
                .iter()
                .enumerate()
                .map(|(k, p)| {
                    let b = uoais::structures::rle::Rle::encode(&p.amodal.to_full(), p.amodal.height, p.amodal.width).map(|r| r.to_bbox()).unwrap_or([0.0; 4]);
                    InstancePrediction {
                        bbox: [b[0], b[1], b[0] + b[2], b[1] + b[3]],
                        score: 0.99 - 0.001 * k as f64,
                        occluded: class_of(p),
                        occlusion_score: None,
                        visible_mask: encode_mask(&p.visible),
                        amodal_mask: encode_mask(&p.amodal),
                        invisible_mask: None,
                    }
                })
                .collect();
            let file = ImagePredictions { image: format!("{name}.png"), height: c.gt.height, width: c.gt.width, instances, foreground: None, occlusion_graph: None, geometry: None, source: None };
            file.write(&prediction_path(pred_dir, &name))?;
            names.push(name);
        }
    }
    Ok(names)
}
