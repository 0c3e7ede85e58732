//! Subcommand definitions and dispatch. Each subcommand is one file with an `Args` struct and `run`.

use clap::{Parser, Subcommand};

mod bench;
mod bench_serve;
mod common;
mod convert;
mod eval;
mod eval_order;
mod infer;
mod parity;
mod plan;
mod serve;
mod synth;
mod threads;
mod train;

#[derive(Parser, Debug)]
#[command(name = "uoais", version, about = "UOAIS-Net: unseen object amodal instance segmentation (RGB-D)")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run UOAIS-Net on an RGB-D pair or an OSD-style folder.
    #[command(
        override_usage = "uoais infer --weights FILE (--rgb FILE --depth FILE | --depth FILE | --dir DIR) --out DIR [OPTIONS]",
        after_help = "Examples:
  uoais infer --weights model_final.pth --rgb color.png --depth depth.png --out out/
  uoais infer --weights model_final.pth --dir OSD-0.20-depth --out out/ --cgnet rgbd_fg.pth   # every frame, CG-Net filter
  uoais infer --weights model_final.pth --rgb c.png --depth d.npy --out out/ --depth-scale 1000   # depth in metres"
    )]
    Infer(infer::Args),
    /// Serve the model over HTTP (POST /v1/segment, GET /v1/model, /healthz, /metrics).
    Serve(serve::Args),
    /// Compare every stage against a golden fixture folder of the official implementation.
    #[command(after_help = "Example:
  uoais parity tests/fixtures/tiny_rgbd --out ours.safetensors")]
    Parity(parity::Args),
    /// Convert a checkpoint: official `.pth` / `.pkl` to `.safetensors`, or export to the
    /// detectron2 `.pth` layout (`OUT.pth`).
    #[command(after_help = "Examples:
  uoais convert model_final.pth model_final.safetensors
  uoais convert output/rgbd/model_final.safetensors model_final.pth   # for the official code")]
    Convert(convert::Args),
    /// Time the pipeline stages.
    #[command(after_help = "Examples:
  uoais bench --preset rgbd --threads 4 --iters 5
  uoais bench --stage backbone --width 320 --height 240")]
    Bench(bench::Args),
    /// Evaluate on OSD / OCID / WISDOM (or saved predictions).
    #[command(after_help = "Examples:
  uoais eval --dataset osd --root datasets/OSD-0.20-depth --predictions preds/osd --out report.json
  uoais eval --dataset ocid --root datasets/OCID-dataset --weights model_final.pth --config rgbd --save-predictions preds/ocid")]
    Eval(eval::Args),
    /// Score a folder of metric cases (golden/metrics layout).
    #[command(after_help = "Example:
  uoais eval-cases tests/fixtures/metrics --out eval_cases_out")]
    EvalCases(eval::CasesArgs),
    /// COCO mask AP/AR from ground-truth and detection JSON files.
    #[command(after_help = "Examples:
  uoais eval-coco --gt instances_gt.json --dt detections.json --out coco.json
  uoais eval-coco --gt instances_gt.json --dt detections.json --bbox --uoais-api")]
    EvalCoco(eval::CocoArgs),
    /// Generate synthetic amodal RGB-D scenes.
    #[command(after_help = "Examples:
  uoais synth --out datasets/UOAIS-Sim --num 2000 --seed 0                      # training data
  uoais synth --out heldout --num 50 --seed 1 --layout osd --scene table --no-noise   # evaluation data")]
    Synth(synth::Args),
    /// Train UOAIS-Net.
    #[command(after_help = "Examples:
  uoais train --config rgbd --data datasets --out output/rgbd --weights R-50.pkl
  uoais train --config docs/train/small_rgbd_320.yaml --data datasets --out output/small --eval heldout --eval-period 500
  uoais train --config rgbd --data datasets --out output/rgbd --resume")]
    Train(train::Args),
    /// Plan the retrieval of an occluded object from saved predictions: which objects to
    /// remove, in which order.
    #[command(after_help = "Examples:
  uoais plan --predictions out/scene.json --target 3 --out plan.json               # plan.json + plan.png
  uoais plan --predictions out/scene.json --target-point 320,240 --rule paper --out plan.json --rgb scene.png")]
    Plan(plan::Args),
    /// Occlusion-order accuracy, edge precision/recall and plan correctness against the exact
    /// occlusion relations `uoais synth` writes.
    #[command(after_help = "Examples:
  uoais eval-order --root heldout --predictions preds/ --out order.json
  uoais eval-order --root heldout --from-ground-truth --perturb erode:2   # the metric's own check")]
    EvalOrder(eval_order::Args),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Infer(a) => infer::run(a),
        Command::Serve(a) => serve::run(a),
        Command::Parity(a) => parity::run(a),
        Command::Convert(a) => convert::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Eval(a) => eval::run(a),
        Command::EvalCases(a) => eval::run_cases(a),
        Command::EvalCoco(a) => eval::run_coco(a),
        Command::Synth(a) => synth::run(a),
        Command::Train(a) => train::run(a),
        Command::Plan(a) => plan::run(a),
        Command::EvalOrder(a) => eval_order::run(a),
    }
}

pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_env("UOAIS_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
}
