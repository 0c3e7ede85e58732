//! Writing a whole dataset: images in parallel (rayon), one seed per image, JSON at the end.

use super::generate::{generate, image_seed, SynthConfig};
use super::png_out::write_rgb8_small;
use super::preview::panel;
use super::{writer_osd, writer_uoais};
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// `annotations/coco_anns_uoais_sim_<split>.json` + `<split>/{tabletop,bin}/{color,depth}/`.
    UoaisSim,
    /// `image_color/`, `disparity/`, `annotation/`, `amodal_annotation/`, `occlusion_annotation/`.
    Osd,
}

#[derive(Debug, Clone)]
pub struct DatasetOptions {
    pub out: PathBuf,
    pub num: u64,
    pub seed: u64,
    /// Split name (UOAIS-Sim folder and JSON name); also part of every image seed, so train and
    /// val drawn with the same seed differ.
    pub split: String,
    pub layout: Layout,
    pub config: SynthConfig,
    /// Worker threads (`None`: rayon's default). Output does not depend on it.
    pub threads: Option<usize>,
    /// Write preview panels of the first this many images to `<out>/preview/`.
    pub preview: u64,
    pub progress: bool,
}

#[derive(Debug, Clone)]
pub struct DatasetSummary {
    pub images: u64,
    pub instances: u64,
    pub occluded_instances: u64,
    pub seconds: f64,
    pub annotation_file: Option<PathBuf>,
}

pub fn write_dataset(o: &DatasetOptions) -> Result<DatasetSummary> {
    o.config.validate().map_err(|e| anyhow::anyhow!("synthetic data settings: {e}"))?;
    let start = std::time::Instant::now();
    std::fs::create_dir_all(&o.out).with_context(|| format!("cannot create output folder {}", o.out.display()))?;
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(t) = o.threads {
        builder = builder.num_threads(t.max(1));
    }
    let pool = builder.build().context("cannot start the worker threads")?;
    let bar = if o.progress { ProgressBar::new(o.num) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("{spinner} {elapsed_precise} [{bar:40}] {pos}/{len} images ({per_sec}, eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let occluded = AtomicU64::new(0);
    let instances = AtomicU64::new(0);
    let entries: Vec<Option<writer_uoais::ImageEntry>> = pool.install(|| {
        (0..o.num)
            .into_par_iter()
            .map(|i| -> Result<Option<writer_uoais::ImageEntry>> {
                let s = generate(&o.config, image_seed(o.seed, &o.split, i));
                instances.fetch_add(s.instances.len() as u64, Ordering::Relaxed);
                occluded.fetch_add(s.instances.iter().filter(|a| a.is_occluded()).count() as u64, Ordering::Relaxed);
                if i < o.preview {
                    let (p, w, h) = panel(&s);
                    let name = format!("{}_{}.png", writer_osd::image_name(i), s.scene.kind.folder());
                    write_rgb8_small(&o.out.join("preview").join(name), &p, w, h)?;
                }
                let entry = match o.layout {
                    Layout::UoaisSim => Some(writer_uoais::write_sample(&o.out, &o.split, i, &s)?),
                    Layout::Osd => {
                        writer_osd::write_sample(&o.out, i, &s)?;
                        None
                    }
                };
                bar.inc(1);
                Ok(entry)
            })
            .collect::<Result<Vec<_>>>()
    })?;
    bar.finish_and_clear();
    let entries: Vec<writer_uoais::ImageEntry> = entries.into_iter().flatten().collect();
    let annotation_file = match o.layout {
        Layout::UoaisSim => {
            let info = serde_json::json!({
                "description": "synthetic amodal RGB-D scenes written by `uoais synth`",
                "seed": o.seed,
                "split": o.split,
                "images": o.num,
                "depth_unit_m": writer_uoais::DEPTH_UNIT_M,
            });
            Some(writer_uoais::write_annotations(&o.out, &o.split, &entries, info)?)
        }
        Layout::Osd => None,
    };
    Ok(DatasetSummary {
        images: o.num,
        instances: instances.into_inner(),
        occluded_instances: occluded.into_inner(),
        seconds: start.elapsed().as_secs_f64(),
        annotation_file,
    })
}
