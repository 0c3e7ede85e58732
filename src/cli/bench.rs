//! `uoais bench`: wall and CPU time of the pipeline stages on the full-size presets with random
//! weights.

use anyhow::{bail, Context, Result};
use candle_core::{DType, Tensor};
use std::path::PathBuf;

use uoais_dev::bench::pipeline::{load_average, synthetic_frame, time_pipeline};
use uoais_dev::bench::random_weights::RandomWeights;
use uoais_dev::bench::train_step::time_train_steps;
use super::threads::{elementwise_threads, set_threads};
use uoais_dev::bench::{format_table, time_stages, Stage};
use uoais::config::{presets, UoaisConfig};
use uoais::modeling::backbone::Backbone;
use uoais::modeling::uoais_net::UoaisNet;
use uoais::predictor::Predictor;
use uoais::preprocess::io::{read_depth, read_rgb, DepthScale};
use uoais::util::trace::Trace;

/// Stages `--stage` accepts.
const STAGES: &[&str] = &["pipeline", "backbone", "bottom_up", "fpn", "gemm", "train", "eval", "serve", "scene"];

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Full-size preset: rgbd or depth.
    #[arg(long, default_value = "rgbd")]
    pub preset: String,
    /// Network input width (INPUT.IMG_SIZE); the frame is resized to it like any input.
    #[arg(long, default_value_t = 640)]
    pub width: usize,
    /// Network input height (INPUT.IMG_SIZE).
    #[arg(long, default_value_t = 480)]
    pub height: usize,
    /// CPU threads (rayon pool and gemm).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Where the pipeline, backbone and train stages run: `cpu`, or `cuda` (GPU 0; a build with
    /// `--features cuda`). Stage times then wait for the GPU at every stage boundary.
    #[arg(long, value_enum, default_value_t)]
    pub device: super::common::DeviceKind,
    /// Timed iterations per stage (after one warm-up run).
    #[arg(long, default_value_t = 3)]
    pub iters: usize,
    /// Comma-separated stages: pipeline (the whole predictor, split by stage), backbone
    /// (bottom-up + FPN), bottom_up, fpn, gemm (one 256×2304 · 2304×19200 matmul: the FPN p2
    /// output conv, to gauge the machine), train (SGD iterations from scratch on a synthetic
    /// set: data, forward, backward, step; see --batch), eval (scoring metric cases in memory
    /// and through saved predictions; see --cases), serve (`uoais serve` under 1, 2, 4
    /// concurrent clients against `uoais infer` per call, with --config/--weights, default the
    /// tiny test model), scene (occlusion graph, retrieval plans, 3-D and table plane on a
    /// synthetic scene of --objects instances at --width × --height, ground-truth masks), or all.
    #[arg(long, default_value = "pipeline")]
    pub stage: String,
    /// Colour image for the pipeline stage (default: a synthetic scene).
    #[arg(long)]
    pub rgb: Option<PathBuf>,
    /// Depth image (uint16 mm PNG) for the pipeline stage (default: a synthetic scene).
    #[arg(long)]
    pub depth: Option<PathBuf>,
    /// Force exactly N detections (score threshold 0, TEST.DETECTIONS_PER_IMAGE N), so the mask
    /// heads' time does not depend on what random weights happen to score.
    /// A comma-separated list (`--detections 100,20`) runs each and adds a table comparing them.
    #[arg(long, value_delimiter = ',')]
    pub detections: Vec<usize>,
    /// ROI_HEADS.SCORE_THRESH_TEST when --detections is not given (preset: 0.05; the official
    /// demo scripts use 0.5).
    #[arg(long, allow_negative_numbers = true)]
    pub score_thresh: Option<f32>,
    /// Images per training iteration for the train stage (SOLVER.IMS_PER_BATCH).
    #[arg(long, default_value_t = 2)]
    pub batch: usize,
    /// How the train stage's convs sum, as `uoais train --precision`.
    #[arg(long, value_enum, default_value_t = super::train::Precision::Reference)]
    pub precision: super::train::Precision,
    /// Model of the train stage instead of --preset at --width × --height: a YAML file or preset
    /// name, at its own input size (e.g. models/depth-small/config.yaml, docs/train/small_rgbd_320.yaml).
    #[arg(long)]
    pub train_config: Option<String>,
    /// Seed of the random weights and of the synthetic scene.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Metric cases for the eval stage (their 640×480 cases, repeated to --eval-images).
    #[arg(long, default_value = "tests/fixtures/metrics")]
    pub cases: PathBuf,
    /// Images the eval stage scores.
    #[arg(long, default_value_t = 200)]
    pub eval_images: usize,
    /// Model config of the serve stage.
    #[arg(long, default_value = "tests/fixtures/tiny_rgbd/config.yaml")]
    pub config: String,
    /// Model weights of the serve stage.
    #[arg(long, default_value = "tests/fixtures/tiny_rgbd/model_final.pth")]
    pub weights: PathBuf,
    /// Concurrent clients of the serve stage, comma-separated.
    #[arg(long, default_value = "1,2,4")]
    pub clients: String,
    /// Requests per client count through the service.
    #[arg(long, default_value_t = 60)]
    pub requests: usize,
    /// Model workers of the service.
    #[arg(long, default_value_t = 1)]
    pub workers: usize,
    /// `uoais infer` runs per client count (one process per call).
    #[arg(long, default_value_t = 12)]
    pub infer_runs: usize,
    /// Instances of the scene stage's synthetic scene.
    #[arg(long, default_value_t = 40)]
    pub objects: usize,
}

fn preset(name: &str) -> Result<UoaisConfig> {
    let mut cfg = match name {
        "rgbd" => presets::rgbd(),
        "depth" => presets::depth(),
        p => bail!("unknown preset {p:?} (rgbd or depth)"),
    };
    cfg.conv = super::common::conv_policy_from_env()?;
    Ok(cfg)
}

pub fn run(a: Args) -> Result<()> {
    set_threads(a.threads)?;
    let wanted: Vec<&str> =
        if a.stage == "all" { STAGES.to_vec() } else { a.stage.split(',').map(str::trim).collect() };
    if let Some(bad) = wanted.iter().find(|s| !STAGES.contains(s)) {
        bail!("unknown stage {bad:?} (one of {STAGES:?} or all)");
    }
    if a.width == 0 || a.height == 0 {
        bail!("--width and --height must be positive");
    }
    // The training precision is the train stage's own (--precision), so it is not shown here.
    let conv = super::common::conv_policy_from_env()?;
    println!(
        "machine: {}; one core now {:.0} GFLOP/s (f32 gemm)",
        uoais_dev::bench::machine::describe(),
        uoais_dev::bench::machine::core_gflops()
    );
    println!(
        "preset {} input {}x{}, conv {:?}, Winograd {:?} (UOAIS_CONV, UOAIS_WINOGRAD), gemm threads {}, elementwise threads {}",
        a.preset,
        a.width,
        a.height,
        conv.lowering,
        conv.winograd,
        candle_core::utils::get_num_threads(),
        elementwise_threads()
    );
    if wanted.contains(&"pipeline") {
        run_pipeline(&a)?;
    }
    if wanted.contains(&"train") {
        run_train(&a)?;
    }
    if wanted.contains(&"eval") {
        uoais_dev::bench::eval_scoring::time_eval_scoring(&a.cases, a.eval_images, uoais::eval::Quirks::Official)?;
    }
    if wanted.contains(&"serve") {
        super::bench_serve::run(&a)?;
    }
    if wanted.contains(&"scene") {
        run_scene(&a)?;
    }
    let parts: Vec<&str> = wanted.into_iter().filter(|s| !["pipeline", "train", "eval", "serve", "scene"].contains(s)).collect();
    if !parts.is_empty() {
        run_parts(&a, &parts)?;
    }
    Ok(())
}

fn run_pipeline(a: &Args) -> Result<()> {
    let counts: Vec<Option<usize>> = if a.detections.is_empty() { vec![None] } else { a.detections.iter().copied().map(Some).collect() };
    let mut runs = Vec::new();
    for n in counts {
        let t = run_pipeline_once(a, n)?;
        runs.push((n.map_or("scored".to_string(), |n| format!("{n} det.")), t));
    }
    if runs.len() > 1 {
        println!("\n{:?}, {} threads, {}x{}:", a.device, a.threads, a.width, a.height);
        print!("{}", uoais_dev::bench::pipeline::comparison_table(&runs));
    }
    Ok(())
}

fn run_pipeline_once(a: &Args, detections: Option<usize>) -> Result<uoais_dev::bench::pipeline::PipelineTimings> {
    let mut cfg = preset(&a.preset)?;
    cfg.input.img_size = (a.width, a.height);
    if let Some(n) = detections {
        cfg.roi_heads.score_thresh_test = 0.0;
        cfg.roi_heads.detections_per_image = n;
    } else if let Some(t) = a.score_thresh {
        cfg.roi_heads.score_thresh_test = t;
    }
    let dev = super::common::open_device(a.device)?;
    let net = UoaisNet::load(&cfg, RandomWeights::seeded(a.seed, DType::F32, &dev))
        .context("building the full-size model with random weights")?;
    let predictor = Predictor::from_net(net, &dev)?;
    let (rgb, depth, source) = match (&a.rgb, &a.depth) {
        (None, None) => {
            let (r, d) = synthetic_frame(a.width, a.height, a.seed)?;
            (Some(r), Some(d), format!("synthetic scene (seed {})", a.seed))
        }
        (r, d) => {
            let rgb = r.as_deref().map(read_rgb).transpose()?;
            let depth = d.as_deref().map(|p| read_depth(p, DepthScale::Auto)).transpose()?;
            (rgb, depth, format!("rgb {:?}, depth {:?}", a.rgb, a.depth))
        }
    };
    let load_before = load_average().unwrap_or_else(|| "?".into());
    let t = time_pipeline(&predictor, rgb.as_ref(), depth.as_ref(), a.iters)?;
    println!(
        "pipeline: {source}; score thresh {}, detections per image {}; {} proposals, {} detections",
        cfg.roi_heads.score_thresh_test, cfg.roi_heads.detections_per_image, t.num_proposals, t.num_detections
    );
    println!(
        "{} iterations after a {:.2} s warm-up on {:?}, {} threads, load average {} before / {} after, peak RSS of the process {}",
        t.samples.len(),
        t.warmup.as_secs_f64(),
        a.device,
        a.threads,
        load_before,
        load_average().unwrap_or_else(|| "?".into()),
        uoais_dev::bench::peak_rss_mib().map_or("?".into(), |m| format!("{m:.0} MiB"))
    );
    print!("{}", t.table());
    Ok(t)
}

fn run_train(a: &Args) -> Result<()> {
    let mut cfg = match &a.train_config {
        Some(spec) => {
            let mut cfg = uoais::config::yaml::resolve_config(spec)?;
            cfg.conv = super::common::conv_policy_from_env()?;
            cfg
        }
        None => {
            let mut cfg = preset(&a.preset)?;
            cfg.input.img_size = (a.width, a.height);
            cfg
        }
    };
    cfg.conv.training_precision = a.precision.into();
    if a.batch == 0 {
        bail!("--batch must be positive");
    }
    cfg.solver.ims_per_batch = a.batch;
    let load_before = load_average().unwrap_or_else(|| "?".into());
    let t = time_train_steps(&cfg, a.iters, a.seed, &super::common::open_device(a.device)?)?;
    println!(
        "train ({}, {}×{}, {:?} precision): {} iterations after a {:.1} s warm-up, batch {}, {} threads, peak RSS {}, load average {} before / {} after",
        a.train_config.as_deref().unwrap_or(&a.preset),
        cfg.input.img_size.0,
        cfg.input.img_size.1,
        a.precision,
        t.iterations,
        t.warmup.as_secs_f64(),
        t.batch,
        a.threads,
        t.peak_rss_mib.map_or("?".into(), |m| format!("{:.0} MiB", m)),
        load_before,
        load_average().unwrap_or_else(|| "?".into())
    );
    print!("{}", t.table(cfg.solver.max_iter));
    Ok(())
}

fn run_parts(a: &Args, wanted: &[&str]) -> Result<()> {
    let cfg = preset(&a.preset)?;
    let dev = super::common::open_device(a.device)?;
    let backbone = Backbone::load(&cfg, RandomWeights::seeded(a.seed, DType::F32, &dev).pp("backbone"))
        .context("building the backbone with random weights")?;
    // The padded network input: like a normalised image (zero mean, pixel-scale spread).
    let d = cfg.input.size_divisibility.max(1);
    let (h, w) = (a.height.div_ceil(d) * d, a.width.div_ceil(d) * d);
    let x = Tensor::randn(0f32, 60., (1, backbone.in_channels(), h, w), &dev)?;
    let feats = backbone.bottom_up(&x, &mut Trace::off())?;

    let mut stages = Vec::new();
    for s in wanted {
        let stage = match *s {
            // Each run waits for the device (a no-op on the CPU): GPU ops return before they ran.
            "backbone" => Stage::new("backbone+fpn", || {
                backbone.forward(&x, &mut Trace::off())?;
                Ok(dev.synchronize()?)
            }),
            "bottom_up" => Stage::new("bottom_up", || {
                backbone.bottom_up(&x, &mut Trace::off())?;
                Ok(dev.synchronize()?)
            }),
            "fpn" => Stage::new("fpn", || {
                backbone.fpn().forward(&feats, &mut Trace::off())?;
                Ok(dev.synchronize()?)
            }),
            _ => {
                let (m, k, n) = (256, 2304, 19200);
                let (lhs, rhs) = (Tensor::randn(0f32, 1., (m, k), &dev)?, Tensor::randn(0f32, 1., (k, n), &dev)?);
                println!("gemm stage: {m}x{k} · {k}x{n} = {:.2} GFLOP per run", 2.0 * (m * k * n) as f64 / 1e9);
                let dev = dev.clone();
                Stage::new("gemm", move || {
                    lhs.matmul(&rhs)?;
                    Ok(dev.synchronize()?)
                })
            }
        };
        stages.push(stage);
    }
    let timings = time_stages(&mut stages, a.iters)?;
    println!("parts on the padded input {w}x{h}, load average {}", load_average().unwrap_or_else(|| "?".into()));
    print!("{}", format_table(&timings, a.threads));
    Ok(())
}

/// The scene layer on ground-truth masks of a synthetic scene: graph (with depth), a plan per
/// instance under both rules, 3-D per instance, the RANSAC plane; best and median of --iters.
fn run_scene(a: &Args) -> Result<()> {
    use std::time::Instant;
    use uoais::scene::{fit_table_plane, instance_geometry, plan_retrieval, InstancePlaces, Intrinsics, PlaneOptions, Rule};
    use uoais::structures::{AmodalInstances, BitMask};
    use uoais::synth::{generate, SceneChoice, SynthConfig};
    let cfg = SynthConfig { width: a.width, height: a.height, scene: SceneChoice::Table, min_objects: a.objects, max_objects: a.objects, ..SynthConfig::default() };
    // The first seed whose scene holds the most instances (placement may fit fewer).
    let s = (a.seed..a.seed + 20).map(|seed| generate(&cfg, seed)).max_by_key(|s| s.instances.len()).context("no scene")?;
    let (w, h) = (s.render.width, s.render.height);
    let mut inst = AmodalInstances::empty((h, w));
    for x in &s.instances {
        let v = BitMask::from_bytes(&x.visible, h, w)?;
        let am = BitMask::from_bytes(&x.amodal, h, w)?;
        inst.invisible_masks.push(am.and_not(&v)?);
        inst.visible_masks.push(v);
        inst.amodal_masks.push(am);
        inst.boxes.push([0.0; 4]);
        inst.scores.push(1.0);
        inst.classes.push(0);
        inst.occluded.push(false);
        inst.occlusion_scores.push(1.0);
    }
    let depth: Vec<f32> = s.depth.iter().map(|&z| z * 1000.0).collect();
    let ki = &s.camera.intrinsics;
    let k = Intrinsics { fx: ki.fx, fy: ki.fy, cx: ki.cx, cy: ki.cy };
    let mut times: Vec<[f64; 5]> = Vec::new();
    let mut edges = 0;
    for _ in 0..a.iters.max(1) + 1 {
        let t0 = Instant::now();
        let g = uoais::build_graph(&inst, Some(&depth), &uoais::GraphOptions::default());
        let t1 = Instant::now();
        let places = InstancePlaces::from_instances(&inst);
        for t in 0..inst.len() {
            for rule in [Rule::Graph, Rule::Paper] {
                plan_retrieval(&g, &places, t, rule)?;
            }
        }
        let t2 = Instant::now();
        let geo = instance_geometry(&inst, Some(&depth), Some(&k));
        let t3 = Instant::now();
        let plane = fit_table_plane(&depth, h, w, &k, &PlaneOptions::default());
        let t4 = Instant::now();
        std::hint::black_box((&geo, &plane));
        edges = g.edges.len();
        let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
        times.push([ms(t0, t1), ms(t1, t2), ms(t2, t3), ms(t3, t4), ms(t0, t4)]);
    }
    times.remove(0); // warm-up
    println!("scene stage: {} instances at {w}x{h}, {edges} occlusion edges, {} timed runs, load average {}", inst.len(), times.len(), load_average().unwrap_or_default());
    let names = ["graph (with depth)", "plans (every target, both rules)", "3-D per instance", "RANSAC plane", "total"];
    for (j, n) in names.iter().enumerate() {
        let mut v: Vec<f64> = times.iter().map(|t| t[j]).collect();
        v.sort_by(|x, y| x.total_cmp(y));
        println!("  {n:<34} best {:>8.2} ms   median {:>8.2} ms", v[0], v[v.len() / 2]);
    }
    Ok(())
}
