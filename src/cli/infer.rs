//! `uoais infer`: UOAIS-Net on one RGB-D pair or an OSD-style folder, as `tools/run_on_OSD.py`
//! does (FEATURES.md §2.1), writing per image `OUT/<stem>.json` (saved-predictions format) and
//! `OUT/<stem>.png` (colour | depth | predictions) instead of showing a window.

use super::common::{Frame, ModelSource, RunArgs};
use uoais::cgnet::Foreground;
use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Instant;
use uoais::output;
use uoais::predictor::Predictor;
use uoais::preprocess::{DepthOptions, DepthScale};
use uoais::util::timing::StageTimer;
use uoais::util::trace::Trace;

/// Depth folder names of the OSD layout, in the order they are looked for.
const DEPTH_DIRS: [&str; 2] = ["disparity", "depth"];
const COLOUR_DIR: &str = "image_color";

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Model config: a preset — `rgbd` (the official RGB-D UOAIS-Net,
    /// R50_rgbdconcat_mlc_occatmask_hom_concat.yaml), `depth` (the official depth-only one,
    /// R50_depth_mlc_occatmask_hom_concat.yaml), `tiny_rgbd` / `tiny_depth` (the reduced-width
    /// test models of tests/fixtures) — or a detectron2-style YAML file (`_BASE_` supported;
    /// unknown keys are refused). Needs --weights; with neither, the shipped model runs.
    #[arg(long)]
    pub config: Option<String>,
    /// Model weights: a `model_final.pth` (detectron2 checkpoint) or a converted `.safetensors`.
    /// The official checkpoints (output/R50_rgbdconcat_mlc_occatmask_hom_concat/model_final.pth
    /// for `rgbd`, output/R50_depth_mlc_occatmask_hom_concat/model_final.pth for `depth`) are on
    /// the Google Drive linked from https://github.com/gist-ailab/uoais (licence: non-commercial
    /// research and education only, see its LICENSE.md); `uoais train` makes your own.
    /// Without --weights (and --config) the model shipped with uoais-rs runs: our own
    /// depth-only network trained on synthetic scenes (docs/models/README.md); with --weights
    /// alone the config is `rgbd`.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Colour image (8-bit PNG/JPEG).
    #[arg(long, conflicts_with = "dir")]
    pub rgb: Option<PathBuf>,
    /// Depth image: 16-bit PNG in millimetres, or a .npy array.
    #[arg(long, conflicts_with = "dir", required_unless_present = "dir")]
    pub depth: Option<PathBuf>,
    /// OSD-style folder: `image_color/*.png` paired by file name with `disparity/*.png` (or `depth/`).
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// ROI score threshold (the official scripts' --confidence-threshold).
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.5)]
    pub score_thresh: f32,
    /// ROI NMS IoU threshold (the official scripts set it equal to the score threshold).
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.5)]
    pub nms_thresh: f32,
    /// `auto` (16-bit millimetres; other units are refused with an explanation), the unit of
    /// the raw values (`mm`, `cm`, `m`, `0.1mm`), or the factor that converts them to
    /// millimetres (1000 for metres). `--depth-unit` is the same option.
    #[arg(long, visible_alias = "depth-unit", allow_negative_numbers = true, default_value = "auto")]
    pub depth_scale: DepthScale,
    /// Treat NaN / infinite depth as missing (0) instead of refusing the file.
    #[arg(long)]
    pub nan_as_invalid: bool,
    /// Use the depth values as millimetres even where they cannot be: 8-bit, metres-like,
    /// flat, or mostly outside the model's range [250, 1500] mm (these are refused otherwise,
    /// with their statistics).
    #[arg(long)]
    pub accept_depth: bool,
    #[command(flatten)]
    pub run: RunArgs,
    /// Write only the JSON, no visualisation PNG.
    #[arg(long)]
    pub no_vis: bool,
    /// CG-Net foreground weights (`rgbd_fg.pth`): drop instances whose visible mask lies less
    /// than half on the foreground (run_on_OSD.py --use-cgnet).
    #[arg(long)]
    pub cgnet: Option<PathBuf>,
    /// Results (boxes, masks, the PNG) at the network's input size (INPUT.IMG_SIZE, 640×480),
    /// as the official scripts write them, instead of the input image's pixel frame (the
    /// default: a 1280×720 input gives 1280×720 masks and boxes in its pixels).
    #[arg(long)]
    pub network_size: bool,
    /// The default now (results in the input image's pixel frame); kept for old scripts.
    #[arg(long, hide = true, conflicts_with = "network_size")]
    pub original_size: bool,
    /// Print the time of each pipeline stage per image.
    #[arg(long)]
    pub timings: bool,
    /// Draw the occlusion graph on the visualisation: arrows occluder → occludee and each
    /// instance's layer number (0 = nothing in front). The JSON always holds the graph.
    #[arg(long)]
    pub vis_graph: bool,
    /// Minimum overlap (pixels) of an occluder's visible mask with the occludee's hidden region
    /// for an occlusion-graph edge.
    #[arg(long, default_value_t = uoais::GraphOptions::default().min_pixels)]
    pub graph_min_pixels: u64,
    /// Camera intrinsics of the output frame, `fx,fy,cx,cy` (pixels) or a JSON file in the ROS
    /// `CameraInfo` layout (`K`/`k`): adds each instance's 3-D centroid and extent (camera
    /// frame, metres, from the visible depth) to the JSON (`geometry`).
    #[arg(long)]
    pub intrinsics: Option<String>,
    /// The ROS node's table-plane filter (spec §13): RANSAC plane of the depth (3 mm, 10
    /// iterations, seeded), instances lying mostly on it dropped; the plane goes in the JSON.
    #[arg(long, requires = "intrinsics")]
    pub plane_filter: bool,
    /// Seed of the plane filter's RANSAC.
    #[arg(long, default_value_t = 0)]
    pub plane_seed: u64,
    /// With --intrinsics: write each instance's visible points as DIR/<stem>_<index>.ply
    /// (ASCII, camera frame, metres).
    #[arg(long, requires = "intrinsics")]
    pub point_clouds: Option<PathBuf>,
    /// RANSAC iterations of the plane filter (the ROS node: 10).
    #[arg(long, default_value_t = 10)]
    pub plane_iterations: usize,
}

/// One image to process.
#[derive(Debug)]
struct Job {
    /// Output file stem.
    stem: String,
    rgb: Option<PathBuf>,
    depth: PathBuf,
}

impl Job {
    fn label(&self) -> String {
        self.rgb.as_ref().unwrap_or(&self.depth).display().to_string()
    }
}

/// Everything loaded once.
struct Ctx {
    predictor: Predictor,
    cgnet: Option<Foreground>,
    depth_opts: DepthOptions,
    out: PathBuf,
    vis: bool,
    network_size: bool,
    timings: bool,
    vis_graph: bool,
    graph: uoais::GraphOptions,
    intrinsics: Option<uoais::scene::Intrinsics>,
    plane: Option<uoais::scene::PlaneOptions>,
    point_clouds: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    let device = a.run.setup()?;
    let model = ModelSource::from_args(a.config.as_deref(), a.weights.as_deref())?;
    let depth_opts = DepthOptions { scale: a.depth_scale, non_finite_as_invalid: a.nan_as_invalid, accept_implausible: a.accept_depth };
    let jobs = match &a.dir {
        Some(dir) => folder_jobs(dir)?,
        None => vec![single_job(&a)?],
    };
    // A single pair is checked before the (slower) model loading, so input mistakes show at once.
    let first = match &a.dir {
        None => Some(Frame::read(jobs[0].rgb.as_deref(), Some(&jobs[0].depth), &depth_opts)?),
        Some(_) => None,
    };
    let intrinsics = a.intrinsics.as_deref().map(uoais::scene::Intrinsics::from_arg).transpose()?;
    if let Some(line) = model.announcement() {
        eprintln!("{line}");
    }
    let (_, predictor) = model.load(a.score_thresh, a.nms_thresh, &device)?;
    if predictor.input_spec().layout.needs_colour() && jobs.iter().any(|j| j.rgb.is_none()) {
        bail!("the {} model needs a colour image: give --rgb", model.config_name());
    }
    let cgnet = a.cgnet.as_deref().map(|p| Foreground::load(p, &device)).transpose()?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create output folder {}", a.out.display()))?;
    let ctx = Ctx { predictor, cgnet, depth_opts, out: a.out.clone(), vis: !a.no_vis, network_size: a.network_size, timings: a.timings, vis_graph: a.vis_graph,
        graph: uoais::GraphOptions { min_pixels: a.graph_min_pixels, ..Default::default() },
        intrinsics,
        point_clouds: a.point_clouds.clone(),
        plane: a.plane_filter.then(|| uoais::scene::PlaneOptions { seed: a.plane_seed, iterations: a.plane_iterations, ..Default::default() }),
    };

    if let Some(frame) = first {
        let line = process(&jobs[0], frame, &ctx)?;
        println!("{line}");
        return Ok(());
    }
    let pb = progress(jobs.len());
    let mut failed = Vec::new();
    for job in &jobs {
        pb.set_message(job.stem.clone());
        let r = Frame::read(job.rgb.as_deref(), Some(&job.depth), &ctx.depth_opts).and_then(|f| process(job, f, &ctx));
        match r {
            Ok(line) => pb.suspend(|| println!("{line}")),
            Err(e) => {
                let (msg, label) = (format!("{e:#}"), job.label());
                let msg = if msg.contains(&label) { msg } else { format!("{label}: {msg}") };
                pb.suspend(|| eprintln!("error: {msg}"));
                failed.push(job.stem.clone());
            }
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    println!("{} of {} written to {}", jobs.len() - failed.len(), plural(jobs.len(), "image"), a.out.display());
    if !failed.is_empty() {
        bail!("{} of {} failed: {}", failed.len(), plural(jobs.len(), "image"), failed.join(", "));
    }
    Ok(())
}

/// `1 instance`, `2 instances`.
pub fn plural(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

fn progress(n: usize) -> ProgressBar {
    let pb = ProgressBar::new(n as u64);
    if let Ok(style) = ProgressStyle::with_template("{msg:>16} [{bar:40}] {pos}/{len} {elapsed_precise} eta {eta}") {
        pb.set_style(style.progress_chars("=> "));
    }
    pb
}

fn single_job(a: &Args) -> Result<Job> {
    let depth = a.depth.clone().context("give --rgb FILE --depth FILE, or --dir DIR")?;
    let named = a.rgb.as_ref().unwrap_or(&depth);
    let stem = named.file_stem().and_then(|s| s.to_str()).filter(|s| !s.is_empty()).unwrap_or("image").to_string();
    Ok(Job { stem, rgb: a.rgb.clone(), depth })
}

/// The images of an OSD-style folder, sorted by name; a colour image without a depth image of
/// the same name becomes a job whose depth path is missing, so it is reported like any other
/// per-image error.
fn folder_jobs(dir: &Path) -> Result<Vec<Job>> {
    let colour = dir.join(COLOUR_DIR);
    if !colour.is_dir() {
        bail!("{} has no {COLOUR_DIR}/ folder (expected the OSD layout: {COLOUR_DIR}/*.png with disparity/*.png)", dir.display());
    }
    let Some(depth_dir) = DEPTH_DIRS.iter().map(|d| dir.join(d)).find(|d| d.is_dir()) else {
        bail!("{} has no depth folder ({})", dir.display(), DEPTH_DIRS.map(|d| format!("{d}/")).join(" or "));
    };
    let mut names: Vec<String> = Vec::new();
    for e in std::fs::read_dir(&colour).with_context(|| format!("cannot list {}", colour.display()))? {
        let p = e.with_context(|| format!("cannot list {}", colour.display()))?.path();
        let is_image = p.extension().and_then(|x| x.to_str()).is_some_and(|x| ["png", "jpg", "jpeg"].contains(&x.to_ascii_lowercase().as_str()));
        if p.is_file() && is_image {
            if let Some(n) = p.file_name().and_then(|n| n.to_str()) {
                names.push(n.to_string());
            }
        }
    }
    names.sort();
    if names.is_empty() {
        bail!("{} holds no .png/.jpg colour images", colour.display());
    }
    Ok(names
        .into_iter()
        .map(|n| {
            let stem = Path::new(&n).file_stem().and_then(|s| s.to_str()).unwrap_or(&n).to_string();
            Job { depth: depth_path(&depth_dir, &n, &stem), rgb: Some(colour.join(&n)), stem }
        })
        .collect())
}

/// The depth file of colour image `name`: the same file name, else the same stem as .png/.npy.
fn depth_path(depth_dir: &Path, name: &str, stem: &str) -> PathBuf {
    let same = depth_dir.join(name);
    if same.is_file() {
        return same;
    }
    ["png", "npy"].iter().map(|x| depth_dir.join(format!("{stem}.{x}"))).find(|p| p.is_file()).unwrap_or(same)
}

/// Runs one frame and writes its outputs; returns the summary line.
fn process(job: &Job, frame: Frame, ctx: &Ctx) -> Result<String> {
    let start = Instant::now();
    let mut timer = if ctx.timings { StageTimer::new() } else { StageTimer::disabled() };
    let out_hw = if ctx.network_size { None } else { frame.size() };
    let mut pred = ctx
        .predictor
        .predict_at(frame.rgb.as_ref(), frame.depth.as_ref(), out_hw, &mut Trace::off(), &mut timer)
        .with_context(|| format!("inference on {} failed", job.label()))?;
    let removed = match &ctx.cgnet {
        Some(fg) => timer.time("cgnet", || fg.filter_demo(&mut pred.instances, &pred.input))?,
        None => 0,
    };
    let secs = start.elapsed().as_secs_f64();

    let image_name = job.rgb.as_ref().unwrap_or(&job.depth).file_name().and_then(|n| n.to_str()).unwrap_or(&job.stem).to_string();
    let json = ctx.out.join(format!("{}.json", job.stem));
    // The depth where it is in the masks' frame: for the plane, the graph and the 3-D.
    let depth_mm = frame.depth.as_ref().filter(|d| (d.height, d.width) == pred.instances.image_size).map(|d| d.mm.as_slice());
    let mut table_plane = None;
    if let (Some(opts), Some(k)) = (&ctx.plane, &ctx.intrinsics) {
        let Some(d) = depth_mm else { bail!("--plane-filter needs the depth image in the output frame (not with --network-size on a resized input)") };
        table_plane = timer.time("plane", || uoais::scene::table_plane_filter(&mut pred.instances, d, k, opts));
    }
    let graph = timer.time("graph", || uoais::build_graph(&pred.instances, depth_mm, &ctx.graph));
    let mut record = output::from_instances(&image_name, &pred.instances);
    record.occlusion_graph = Some(graph);
    if let Some(k) = &ctx.intrinsics {
        let instances = timer.time("geometry", || uoais::scene::instance_geometry(&pred.instances, depth_mm, Some(k)));
        record.geometry = Some(uoais::scene::SceneGeometry { intrinsics: *k, instances, table_plane });
        if let (Some(dir), Some(d)) = (&ctx.point_clouds, depth_mm) {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
            for (i, m) in pred.instances.visible_masks.iter().enumerate() {
                let pts = uoais::scene::geometry::mask_points(m, d, k);
                let path = dir.join(format!("{}_{i}.ply", job.stem));
                std::fs::write(&path, uoais::scene::geometry::ply_bytes(&pts)).with_context(|| format!("cannot write {}", path.display()))?;
            }
        }
    }
    record.write(&json)?;
    let mut written = json.display().to_string();
    if ctx.vis {
        let png = ctx.out.join(format!("{}.png", job.stem));
        // The images the model saw where they are in the output's frame, else the input's.
        let at_network_size = pred.instances.image_size == pred.input.image_size();
        let original = (!at_network_size).then_some((frame.rgb.as_ref(), frame.depth.as_ref()));
        let mut img = pred.visualization(original)?;
        if let (true, Some(graph)) = (ctx.vis_graph, record.occlusion_graph.as_ref()) {
            output::overlay_occlusion_graph(&mut img, &pred.instances, graph);
        }
        output::write_png_image(&png, &img).with_context(|| format!("cannot write {}", png.display()))?;
        written = format!("{written}, {}", png.display());
    }
    let inst = &pred.instances;
    let occluded = inst.occluded.iter().filter(|&&o| o).count();
    let (h, w) = inst.image_size;
    let mut line = format!("{}: {} ({occluded} occluded) at {w}x{h}", image_name, plural(inst.len(), "instance"));
    if ctx.cgnet.is_some() {
        line += &format!(", {removed} removed by CG-Net");
    }
    line += &format!(", {secs:.2} s -> {written}");
    if ctx.timings {
        let stages: Vec<String> = timer.entries().iter().map(|(s, d)| format!("{s} {:.3}", d.as_secs_f64())).collect();
        line += &format!("\n  stages (s): {}; proposals {}", stages.join(", "), pred.num_proposals);
    }
    Ok(line)
}

#[cfg(test)]
mod tests {
    #[test]
    fn plural_counts() {
        assert_eq!(super::plural(0, "instance"), "0 instances");
        assert_eq!(super::plural(1, "instance"), "1 instance");
        assert_eq!(super::plural(2, "image"), "2 images");
    }
}
