//! `uoais synth`: generate synthetic amodal RGB-D scenes (UOAIS-Sim or OSD layout).

use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::sync::Arc;
use uoais::synth::mesh_io::{load_mesh, mesh_files};
use uoais::synth::sensor::SensorModel;
use uoais::synth::shapes::UserMesh;
use uoais::synth::{write_dataset, DatasetOptions, Layout, SceneChoice, SynthConfig};

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SceneArg {
    /// Objects on a table top (2.4 x 1.8 m).
    Table,
    /// Objects in an open bin standing on the table.
    Bin,
    /// Table or bin, with equal probability per image.
    Mixed,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum LayoutArg {
    /// Training data: `annotations/coco_anns_uoais_sim_<split>.json` + `<split>/{tabletop,bin}/{color,depth}/`
    /// (depth in 0.1 mm, as UOAIS-Sim), read by `uoais train --data`.
    UoaisSim,
    /// Evaluation data: `image_color/`, `disparity/` (depth in mm), `annotation/`,
    /// `amodal_annotation/`, `occlusion_annotation/`, read by `uoais eval --dataset osd` and `uoais infer --dir`.
    Osd,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder (UOAIS-Sim layout: the `UOAIS-Sim` folder itself).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of images.
    #[arg(long, default_value_t = 10)]
    pub num: u64,
    /// Run seed; image i uses a seed derived from (seed, split, i).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// What the camera looks at.
    #[arg(long, value_enum, default_value_t = SceneArg::Mixed)]
    pub scene: SceneArg,
    /// Objects per image: `N` or `MIN..MAX` (inclusive).
    #[arg(long, default_value = "1..40")]
    pub objects: String,
    /// Folder of .obj / .ply meshes to mix with the primitives.
    #[arg(long)]
    pub meshes: Option<PathBuf>,
    /// Probability that an object is one of the --meshes.
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.5)]
    pub mesh_fraction: f64,
    /// Folder layout and depth unit of the output.
    #[arg(long, value_enum, default_value_t = LayoutArg::UoaisSim)]
    pub layout: LayoutArg,
    /// Split name (UOAIS-Sim: `train`, `val`).
    #[arg(long, default_value = "train")]
    pub split: String,
    /// Worker threads (default: all cores). The output does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Image width in pixels (8 to 8192).
    #[arg(long, default_value_t = 640)]
    pub width: usize,
    /// Image height in pixels (8 to 8192).
    #[arg(long, default_value_t = 480)]
    pub height: usize,
    /// Focal length in pixels (default: 615 · width / 640, a RealSense D435).
    #[arg(long, allow_negative_numbers = true)]
    pub focal: Option<f64>,
    /// Also blank bands of depth along the image borders (top and right up to 10 %, bottom and
    /// left sometimes), as a depth camera registered to a wider colour camera leaves them (the
    /// OSD frames show them).
    #[arg(long, conflicts_with = "no_noise")]
    pub border_bands: bool,
    /// Write exact depth and colour (no sensor artefacts, no colour noise).
    #[arg(long)]
    pub no_noise: bool,
    /// Light the scene without cast shadows (objects and table are still shaded).
    #[arg(long)]
    pub no_shadows: bool,
    /// Do not annotate objects with fewer visible pixels.
    #[arg(long, default_value_t = 1)]
    pub min_visible: u64,
    /// Also write preview panels (RGB, depth, visible, amodal) of the first N images to OUT/preview/.
    #[arg(long, default_value_t = 0)]
    pub preview: u64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Parses `N` or `MIN..MAX` (also `MIN..=MAX`).
pub fn parse_objects(s: &str) -> Result<(usize, usize)> {
    let parse = |t: &str| t.trim().parse::<usize>().with_context(|| format!("--objects: {t:?} is not a count"));
    let (lo, hi) = match s.split_once("..") {
        Some((a, b)) => (parse(a)?, parse(b.trim_start_matches('='))?),
        None => {
            let n = parse(s)?;
            (n, n)
        }
    };
    if lo > hi {
        bail!("--objects {s}: minimum exceeds maximum");
    }
    if hi > 254 {
        bail!("--objects {s}: at most 254 objects per image");
    }
    Ok((lo, hi))
}

pub fn run(a: Args) -> Result<()> {
    let (min_objects, max_objects) = parse_objects(&a.objects)?;
    if a.width < 8 || a.height < 8 || a.width > 8192 || a.height > 8192 {
        bail!("--width/--height must be between 8 and 8192");
    }
    let mut meshes = Vec::new();
    if let Some(dir) = &a.meshes {
        for p in mesh_files(dir)? {
            let m = load_mesh(&p)?;
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let um = UserMesh::new(name, &m).with_context(|| format!("{}: mesh has no extent", p.display()))?;
            meshes.push(Arc::new(um));
        }
        if meshes.is_empty() {
            bail!("--meshes {}: no .obj or .ply files there", dir.display());
        }
    }
    let config = SynthConfig {
        width: a.width,
        height: a.height,
        focal: a.focal,
        scene: match a.scene {
            SceneArg::Table => SceneChoice::Table,
            SceneArg::Bin => SceneChoice::Bin,
            SceneArg::Mixed => SceneChoice::Mixed,
        },
        min_objects,
        max_objects,
        meshes,
        mesh_fraction: a.mesh_fraction,
        sensor: (!a.no_noise).then(|| SensorModel { border_bands: a.border_bands, ..SensorModel::default() }),
        colour_noise: if a.no_noise { 0.0 } else { 2.0 },
        shadows: !a.no_shadows,
        min_visible_pixels: a.min_visible,
    };
    let opts = DatasetOptions {
        out: a.out,
        num: a.num,
        seed: a.seed,
        split: a.split,
        layout: match a.layout {
            LayoutArg::UoaisSim => Layout::UoaisSim,
            LayoutArg::Osd => Layout::Osd,
        },
        config,
        threads: a.threads,
        preview: a.preview,
        progress: !a.quiet,
    };
    let s = write_dataset(&opts)?;
    eprintln!(
        "wrote {} images, {} instances ({} occluded) to {} in {:.1} s ({:.1} images/s)",
        s.images,
        s.instances,
        s.occluded_instances,
        opts.out.display(),
        s.seconds,
        s.images as f64 / s.seconds.max(1e-9)
    );
    if let Some(f) = s.annotation_file {
        eprintln!("annotations: {}", f.display());
    }
    Ok(())
}
