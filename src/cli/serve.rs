//! `uoais serve`: the model loaded once behind HTTP (the `uoais-serve` crate does the serving).

use super::common::{ModelSource, RunArgs};
use anyhow::{bail, Context, Result};
use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;
use uoais::Foreground;
use uoais_serve::{serve, shutdown_signal, ModelSegmenter, ServeOptions};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Model config: preset `rgbd` or `depth`, or a YAML file (needs --weights).
    #[arg(long)]
    pub config: Option<String>,
    /// Model weights: the official `model_final.pth` or a converted `.safetensors`; with
    /// --weights alone the config is `rgbd`. Without either: the shipped model (see `infer --help`).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Address to listen on (port 0: any free port, printed at start). Anything but loopback
    /// exposes the model: set --token-file then.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// Model workers: requests that run at once (each uses the --threads pool).
    #[arg(long, default_value_t = 1)]
    pub workers: usize,
    /// Requests that may wait for a free worker; one more is answered 503 with Retry-After.
    #[arg(long, default_value_t = 4)]
    pub queue: usize,
    /// Longest time, in seconds, from a request's arrival to its answer (504 past it).
    #[arg(long, default_value_t = 60.0)]
    pub timeout: f64,
    /// Largest request body in MiB (413 past it).
    #[arg(long, default_value_t = 32.0)]
    pub max_body_mb: f64,
    /// File holding a bearer token: every endpoint but /healthz then needs
    /// `Authorization: Bearer TOKEN`.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// Default ROI score threshold (a request's `score_thresh` overrides it).
    #[arg(long, default_value_t = 0.5)]
    pub score_thresh: f32,
    /// Default ROI NMS IoU threshold (a request's `nms_thresh` overrides it).
    #[arg(long, default_value_t = 0.5)]
    pub nms_thresh: f32,
    /// CG-Net foreground weights (`rgbd_fg.pth`): every answer drops the instances whose
    /// visible mask lies less than half on the foreground (as `uoais infer --cgnet`).
    #[arg(long)]
    pub cgnet: Option<PathBuf>,
    #[command(flatten)]
    pub run: RunArgs,
}

pub fn run(a: Args) -> Result<()> {
    if a.workers == 0 {
        bail!("--workers must be at least 1");
    }
    if !(a.timeout.is_finite() && a.timeout > 0.0) {
        bail!("--timeout must be a positive number of seconds, got {}", a.timeout);
    }
    if !(a.max_body_mb.is_finite() && a.max_body_mb > 0.0) {
        bail!("--max-body-mb must be a positive number, got {}", a.max_body_mb);
    }
    let token = a.token_file.as_deref().map(read_token).transpose()?;
    let model = ModelSource::from_args(a.config.as_deref(), a.weights.as_deref())?;
    let device = a.run.setup()?;
    if let Some(line) = model.announcement() {
        eprintln!("{line}");
    }
    let (_, predictor) = model.load(a.score_thresh, a.nms_thresh, &device)?;
    let cgnet = a.cgnet.as_ref().map(|p| Foreground::load(p, &device).map(|f| (f, p.clone()))).transpose()?;
    let device_name = format!("{:?}", a.run.device).to_lowercase();
    let segmenter = ModelSegmenter::new(predictor, cgnet, &model.config_name(), model.weights(), &device_name)?;
    let opts = ServeOptions {
        workers: a.workers,
        queue: a.queue,
        request_timeout: Duration::from_secs_f64(a.timeout),
        max_body_bytes: (a.max_body_mb * 1024.0 * 1024.0) as usize,
        token,
        io_threads: 2,
    };
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(opts.io_threads).enable_all().build()?;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(a.addr).await.with_context(|| format!("cannot listen on {}", a.addr))?;
        let addr = listener.local_addr()?;
        if !addr.ip().is_loopback() && opts.token.is_none() {
            eprintln!("warning: listening on {addr} without --token-file: anyone who reaches this address can use the model");
        }
        // The first stdout line: scripts (and the tests) read the port from it.
        println!("uoais serve: listening on http://{addr} ({} workers, queue {})", opts.workers, opts.queue);
        std::io::stdout().flush()?;
        serve(listener, Arc::new(segmenter), opts, async {
            shutdown_signal().await;
            eprintln!("uoais serve: shutting down; finishing the requests in flight");
        })
        .await?;
        eprintln!("uoais serve: stopped");
        Ok(())
    })
}

fn read_token(path: &std::path::Path) -> Result<String> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read the token file {}", path.display()))?;
    let token = text.trim().to_string();
    if token.is_empty() {
        bail!("the token file {} is empty", path.display());
    }
    if token.chars().any(|c| c.is_whitespace() || c.is_control()) {
        bail!("the token in {} holds whitespace or control characters", path.display());
    }
    Ok(token)
}
