//! `uoais serve`: UOAIS-Net behind HTTP. The model is loaded once; requests go through a bounded
//! pool of model workers (OS threads: inference is CPU work, kept off the async runtime) with a
//! bounded queue in front (full → 503 with `Retry-After`).
//!
//! * `POST /v1/segment` — multipart parts `rgb` (PNG/JPEG) and `depth` (16-bit PNG in mm, or
//!   `.npy`), options `score_thresh`, `nms_thresh`, `depth_scale`, `nan_as_invalid`,
//!   `accept_depth`, `original_size` (default true), `vis` as form fields or query parameters → the
//!   JSON `uoais infer` writes
//!   (plus `vis_png`, a base64 PNG, with `vis=true`);
//! * `GET /v1/model` — config, input size, weights file and SHA-256, defaults, pool size;
//! * `GET /healthz` — `{"status":"ok"}` (never behind the token);
//! * `GET /metrics` — Prometheus text: requests by endpoint and status, latency histogram, queue
//!   depth, busy workers, model time by stage, worker restarts.
//!
//! Errors are `{"error": code, "detail": message}` with a 4xx status for anything the client
//! sent (the message is the one `uoais infer` prints), 500 only for a panic inside a worker
//! (the worker is then replaced), 503 when the queue is full or the server is shutting down,
//! 504 when the request waited past `request_timeout`.
//!
//! The service takes any [`Segmenter`]: [`ModelSegmenter`] is the real model; tests wrap it to
//! block or panic on purpose.

pub mod error;
pub mod http;
pub mod metrics;
pub mod model;
pub mod pool;
pub mod server;

pub use error::ApiError;
pub use model::{sha256_file, ModelSegmenter, SegmentOptions, SegmentOutput, SegmentRequest, Segmenter, Upload, WeightsSource};
pub use server::{serve, shutdown_signal, RunningServer, ServeOptions};
