//! Subcommand definitions and dispatch. Each subcommand is one file with an `Args` struct and `run`.

use clap::{Parser, Subcommand};

mod bench;
mod bench_serve;
mod common;
mod convert;
mod eval;
mod infer;
mod parity;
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
    Infer(infer::Args),
    /// Serve the model over HTTP (POST /v1/segment, GET /v1/model, /healthz, /metrics).
    Serve(serve::Args),
    /// Compare every stage against a golden fixture folder of the official implementation.
    Parity(parity::Args),
    /// Convert a checkpoint: official `.pth` / `.pkl` to `.safetensors`, or export to the
    /// detectron2 `.pth` layout (`OUT.pth`).
    Convert(convert::Args),
    /// Time the pipeline stages.
    Bench(bench::Args),
    /// Evaluate on OSD / OCID / WISDOM (or saved predictions).
    Eval(eval::Args),
    /// Score a folder of metric cases (golden/metrics layout).
    EvalCases(eval::CasesArgs),
    /// COCO mask AP/AR from ground-truth and detection JSON files.
    EvalCoco(eval::CocoArgs),
    /// Generate synthetic amodal RGB-D scenes.
    Synth(synth::Args),
    /// Train UOAIS-Net.
    Train(train::Args),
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
    }
}

pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_env("UOAIS_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
}
