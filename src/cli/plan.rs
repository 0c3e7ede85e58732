//! `uoais plan`: which objects to remove, in which order, before grasping a target — from a
//! saved predictions file (`uoais infer`'s JSON) and its occlusion graph (recomputed from the
//! masks when the file has none), or from a frame the model segments first (`--depth`, `--rgb`;
//! the shipped model unless `--weights`). Writes the plan JSON and a PNG with the order numbered.

use super::common::{Frame, ModelSource};
use anyhow::{bail, Context, Result};
use serde_json::json;
use std::path::{Path, PathBuf};
use uoais::preprocess::DepthOptions;
use uoais::util::atomic::write_atomic;
use uoais::{StageTimer, Trace};
use uoais::output::predictions::ImagePredictions;
use uoais::scene::{plan_for_places, InstancePlaces, Rule, Target};
use uoais::{build_graph, output, GraphOptions};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A predictions file (`uoais infer` writes OUT/<stem>.json).
    #[arg(long, required_unless_present = "depth")]
    pub predictions: Option<PathBuf>,
    /// Instead of --predictions: segment this depth image (16-bit mm) first, with --rgb when the
    /// model needs colour; the results are in its pixel frame.
    #[arg(long, conflicts_with_all = ["predictions", "rebuild_graph"])]
    pub depth: Option<PathBuf>,
    /// With --depth: model weights (default: the shipped model; see `uoais infer --help`).
    #[arg(long, requires = "depth")]
    pub weights: Option<PathBuf>,
    /// With --depth and --weights: the model config (default `rgbd`).
    #[arg(long, requires = "depth")]
    pub config: Option<String>,
    /// With --depth: camera intrinsics `fx,fy,cx,cy` (or a CameraInfo JSON), so "nearest" is
    /// measured in metres between the objects' 3-D centroids (as from a predictions file
    /// written by `infer --intrinsics`).
    #[arg(long, requires = "depth")]
    pub intrinsics: Option<String>,
    /// With --depth: the model's ROI score threshold.
    #[arg(long, requires = "depth", default_value_t = 0.5)]
    pub score_thresh: f32,
    #[command(flatten)]
    pub run: super::common::RunArgs,
    /// The target's instance index (its position in the file's `instances`).
    #[arg(long, conflicts_with = "target_point", required_unless_present = "target_point")]
    pub target: Option<usize>,
    /// The target as a pixel `X,Y` of the predictions' frame: the object seen there, or the
    /// object whose hidden part is there.
    #[arg(long, value_parser = parse_point)]
    pub target_point: Option<(usize, usize)>,
    /// `graph`: remove exactly the target's transitive occluders, leaves first, nearest first;
    /// `paper`: the paper's demo rule, remove the nearest unoccluded object until the target is
    /// unoccluded (nearest = visible centroid closest to the target's amodal centroid, pixels;
    /// metres between 3-D centroids when the camera is known: --intrinsics, or a predictions
    /// file written by `infer --intrinsics`).
    #[arg(long, value_parser = super::common::choices(&Rule::ALL, Rule::name), default_value = "graph")]
    pub rule: Rule,
    /// Plan JSON to write.
    #[arg(long)]
    pub out: PathBuf,
    /// The picture (default: the --out path with `.png`): left the occlusion graph (arrows
    /// occluder → occludee, each object's layer, 0 = nothing in front), right the target
    /// (green) and the objects to remove numbered in order (red).
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Colour image to draw on (default: the masks on a dark background); with --depth also the
    /// model's colour input.
    #[arg(long)]
    pub rgb: Option<PathBuf>,
    /// Rebuild the occlusion graph from the masks (without depth) even when the file holds one.
    #[arg(long)]
    pub rebuild_graph: bool,
}

fn parse_point(s: &str) -> Result<(usize, usize), String> {
    let (x, y) = s.split_once(',').ok_or_else(|| format!("expected X,Y (pixels), got {s:?}"))?;
    let p = |v: &str| v.trim().parse::<usize>().map_err(|_| format!("expected X,Y with non-negative integer pixels, got {s:?}"));
    Ok((p(x)?, p(y)?))
}

/// The instances and their graph, with the name of where they came from.
struct Scene {
    source: String,
    image: String,
    inst: uoais::structures::AmodalInstances,
    graph: uoais::OcclusionGraph,
    /// Visible 3-D centroids (m), when the camera is known.
    centroids_m: Option<Vec<Option<[f64; 3]>>>,
}

fn from_predictions(path: &Path, rebuild_graph: bool) -> Result<Scene> {
    let preds = ImagePredictions::read(path)?;
    let inst = output::to_instances(&preds).with_context(|| format!("cannot decode {}", path.display()))?;
    let graph = match &preds.occlusion_graph {
        Some(g) if !rebuild_graph && g.num_instances == inst.len() => g.clone(),
        _ => build_graph(&inst, None, &GraphOptions::default()),
    };
    let centroids_m = preds.geometry.as_ref().map(|g| g.instances.iter().map(|i| i.centroid_m).collect());
    Ok(Scene { source: path.display().to_string(), image: preds.image, inst, graph, centroids_m })
}

/// Segments the frame with the model, as `uoais infer` does (results in the frame's pixels).
fn from_model(a: &Args, depth: &Path) -> Result<Scene> {
    let model = ModelSource::from_args(a.config.as_deref(), a.weights.as_deref())?;
    let frame = Frame::read(a.rgb.as_deref(), Some(depth), &DepthOptions::default())?;
    let device = a.run.setup()?;
    if let Some(line) = model.announcement() {
        eprintln!("{line}");
    }
    let (_, predictor) = model.load(a.score_thresh, 0.5, &device)?;
    if predictor.input_spec().layout.needs_colour() && frame.rgb.is_none() {
        bail!("the {} model needs a colour image: give --rgb", model.config_name());
    }
    let pred = predictor.predict_at(frame.rgb.as_ref(), frame.depth.as_ref(), frame.size(), &mut Trace::off(), &mut StageTimer::disabled())?;
    let graph = uoais::scene::graph_of_frame(&pred.instances, frame.depth.as_ref(), &GraphOptions::default());
    let image = a.rgb.as_deref().unwrap_or(depth).file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
    let centroids_m = match &a.intrinsics {
        Some(k) => {
            let k = uoais::scene::Intrinsics::from_arg(k)?;
            let depth_mm = frame.depth.as_ref().map(|d| d.mm.as_slice());
            Some(uoais::scene::instance_geometry(&pred.instances, depth_mm, Some(&k)).into_iter().map(|g| g.centroid_m).collect())
        }
        None => None,
    };
    Ok(Scene { source: format!("{} on {}", model.config_name(), depth.display()), image, inst: pred.instances, graph, centroids_m })
}

pub fn run(a: Args) -> Result<()> {
    let scene = match (&a.predictions, &a.depth) {
        (Some(p), _) => from_predictions(p, a.rebuild_graph)?,
        (None, Some(d)) => from_model(&a, d)?,
        (None, None) => bail!("give --predictions FILE, or --depth FILE (and --rgb) to segment a frame first"),
    };
    let Scene { source, image, inst, graph, centroids_m } = scene;
    let mut places = InstancePlaces::from_instances(&inst);
    if let Some(c) = &centroids_m {
        places = places.with_metric_centroids(c);
    }
    let nearest = if places.centroids_m.is_some() {
        "3-D distance (metres, camera frame) between the visible-depth centroids of the candidate and the target"
    } else {
        "image distance (pixels) from the candidate's visible-mask centroid to the target's amodal-mask centroid"
    };
    let target = match (a.target, a.target_point) {
        (Some(i), _) => Target::Index(i),
        (None, Some((x, y))) => Target::Point(x, y),
        (None, None) => bail!("give --target N or --target-point X,Y"),
    };
    let plan = plan_for_places(&inst, &graph, &places, target, a.rule).with_context(|| format!("cannot plan on {source}"))?;
    let record = json!({
        "predictions": source,
        "image": image,
        "target": plan.target,
        "target_point": a.target_point.map(|(x, y)| [x, y]),
        "rule": a.rule.name(),
        "target_occluded": plan.target_occluded,
        "required": plan.required,
        "steps": plan.steps,
        "nearest": nearest,
    });
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    write_atomic(&a.out, serde_json::to_string_pretty(&record)?.as_bytes()).with_context(|| format!("cannot write {}", a.out.display()))?;
    let png = a.png.clone().unwrap_or_else(|| a.out.with_extension("png"));
    let background = match &a.rgb {
        Some(p) => image::open(p).with_context(|| format!("cannot read {}", p.display()))?.to_rgb8(),
        None => {
            let (h, w) = inst.image_size;
            let mut img = image::RgbImage::from_pixel(w as u32, h as u32, image::Rgb([40, 40, 40]));
            for m in &inst.visible_masks {
                for (y, x) in m.ones() {
                    img.put_pixel(x as u32, y as u32, image::Rgb([150, 150, 150]));
                }
            }
            img
        }
    };
    // Left: the occlusion graph (arrows occluder → occludee, layer numbers); right: the plan.
    let mut left = background.clone();
    output::draw_occlusion_graph(&mut left, &inst, &graph);
    let right = output::draw_plan(&background, &inst, &plan)?;
    let mut pic = image::RgbImage::new(2 * left.width(), left.height());
    image::imageops::replace(&mut pic, &left, 0, 0);
    image::imageops::replace(&mut pic, &right, i64::from(left.width()), 0);
    output::write_png_image(&png, &pic)?;
    let order: Vec<String> = plan.order().iter().map(|i| i.to_string()).collect();
    if plan.steps.is_empty() {
        println!("target {} is not occluded: nothing to remove -> {}, {}", plan.target, a.out.display(), png.display());
    } else {
        println!("target {} ({} rule): remove {} -> {}, {}", plan.target, a.rule.name(), order.join(", "), a.out.display(), png.display());
    }
    Ok(())
}
