//! What a worker runs: the [`Segmenter`] trait and the real model behind it.

use crate::error::ApiError;
use anyhow::{Context, Result};
use axum::http::StatusCode;
use base64::Engine as _;
use sha2::{Digest, Sha256};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use uoais::{check_pair, decode_depth_with, decode_rgb, output, DepthOptions, DepthScale, Foreground, PredictOptions, Predictor, StageTimer, Trace};

/// One uploaded file.
#[derive(Debug, Clone)]
pub struct Upload {
    /// How messages and the JSON's `image` name it: the upload's file name, else the part name.
    pub name: String,
    pub bytes: Vec<u8>,
}

/// The per-request options (`uoais infer`'s flags of the same names).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentOptions {
    pub score_thresh: Option<f32>,
    pub nms_thresh: Option<f32>,
    pub depth_scale: DepthScale,
    pub nan_as_invalid: bool,
    /// Run on depth the plausibility checks refuse (`uoais infer --accept-depth`).
    pub accept_depth: bool,
    /// Results at the input's resolution (the default, as `uoais infer`); `false` gives the
    /// network's (`uoais infer --network-size`).
    pub original_size: bool,
    /// Also return the visualisation PNG (`vis_png`, base64).
    pub vis: bool,
    /// Camera intrinsics of the depth image (`fx,fy,cx,cy`): adds the `geometry` section, as
    /// `uoais infer --intrinsics`.
    pub intrinsics: Option<uoais::scene::Intrinsics>,
    /// The table-plane filter of `uoais infer --plane-filter` (needs `intrinsics`).
    pub plane_filter: bool,
}

impl Default for SegmentOptions {
    fn default() -> Self {
        SegmentOptions {
            score_thresh: None,
            nms_thresh: None,
            depth_scale: DepthScale::default(),
            nan_as_invalid: false,
            accept_depth: false,
            original_size: true,
            vis: false,
            intrinsics: None,
            plane_filter: false,
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct SegmentRequest {
    pub rgb: Option<Upload>,
    pub depth: Option<Upload>,
    pub options: SegmentOptions,
}

/// A worker's answer: the JSON body, and how long each stage took (for `/metrics`).
#[derive(Debug, Clone)]
pub struct SegmentOutput {
    pub json: String,
    pub stages: Vec<(&'static str, Duration)>,
}

/// What the worker pool runs. Implementations must be callable from several threads at once.
pub trait Segmenter: Send + Sync + 'static {
    fn segment(&self, req: &SegmentRequest) -> Result<SegmentOutput, ApiError>;
    /// The `GET /v1/model` document.
    fn info(&self) -> serde_json::Value;
}

/// The UOAIS-Net model, loaded once.
pub struct ModelSegmenter {
    predictor: Predictor,
    cgnet: Option<Foreground>,
    config: String,
    info: serde_json::Value,
}

/// A file's SHA-256 as lowercase hex, and its size in bytes.
pub fn sha256_file(path: &Path) -> Result<(String, u64)> {
    let mut f = std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf).with_context(|| format!("cannot read {}", path.display()))?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        n += k as u64;
    }
    Ok((h.finalize().iter().map(|b| format!("{b:02x}")).collect(), n))
}

/// Where the served weights come from, for `/v1/model`.
#[derive(Debug, Clone, Copy)]
pub enum WeightsSource<'a> {
    File(&'a Path),
    /// The model compiled into the library (`uoais::DEFAULT_MODEL`).
    Shipped(&'a uoais::ShippedModel),
}

fn weights_doc(w: WeightsSource) -> Result<serde_json::Value> {
    match w {
        WeightsSource::File(p) => file_doc(p),
        WeightsSource::Shipped(m) => {
            let sha: String = Sha256::digest(m.weights()).iter().map(|b| format!("{b:02x}")).collect();
            Ok(serde_json::json!({
                "file": "model.safetensors",
                "shipped": m.name,
                "iterations": m.iterations(),
                "bytes": m.weights().len(),
                "sha256": sha,
            }))
        }
    }
}

fn file_doc(path: &Path) -> Result<serde_json::Value> {
    let (sha, bytes) = sha256_file(path)?;
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    Ok(serde_json::json!({ "file": name, "path": path.display().to_string(), "bytes": bytes, "sha256": sha }))
}

impl ModelSegmenter {
    /// `config`: the config as the user named it (preset or YAML path), for `/v1/model` and
    /// the messages; `weights` (and `cgnet`) are hashed for `/v1/model`.
    pub fn new(predictor: Predictor, cgnet: Option<(Foreground, PathBuf)>, config: &str, weights: WeightsSource, device: &str) -> Result<ModelSegmenter> {
        let spec = predictor.input_spec();
        let t = predictor.thresholds();
        let layout = match (spec.layout.needs_colour(), spec.layout.needs_depth()) {
            (true, true) => "rgbd",
            (false, true) => "depth",
            _ => "rgb",
        };
        let info = serde_json::json!({
            "config": config,
            "layout": layout,
            "input_size": { "width": spec.img_size.0, "height": spec.img_size.1 },
            "weights": weights_doc(weights)?,
            "cgnet": cgnet.as_ref().map(|(_, p)| file_doc(p)).transpose()?,
            "score_thresh": t.score,
            "nms_thresh": t.nms,
            "device": device,
            "version": env!("CARGO_PKG_VERSION"),
        });
        Ok(ModelSegmenter { predictor, cgnet: cgnet.map(|(f, _)| f), config: config.to_string(), info })
    }

    pub fn predictor(&self) -> &Predictor {
        &self.predictor
    }
}

impl Segmenter for ModelSegmenter {
    fn info(&self) -> serde_json::Value {
        self.info.clone()
    }

    fn segment(&self, req: &SegmentRequest) -> Result<SegmentOutput, ApiError> {
        let o = &req.options;
        let layout = self.predictor.input_spec().layout;
        let depth_up = req.depth.as_ref().ok_or_else(|| {
            ApiError::bad_request("missing_part", "missing part `depth`: the depth image (16-bit PNG in millimetres, or a .npy array)")
        })?;
        if layout.needs_colour() && req.rgb.is_none() {
            return Err(ApiError::bad_request("missing_part", format!("the {} model needs a colour image: give the `rgb` part", self.config)));
        }
        let mut timer = StageTimer::new();
        let (rgb, depth) = timer.time("decode", || -> Result<_, ApiError> {
            let rgb = req.rgb.as_ref().map(|u| decode_rgb(Path::new(&u.name), &u.bytes)).transpose().map_err(|e| ApiError::input(&e))?;
            let opts = DepthOptions { scale: o.depth_scale, non_finite_as_invalid: o.nan_as_invalid, accept_implausible: o.accept_depth };
            let depth = decode_depth_with(Path::new(&depth_up.name), &depth_up.bytes, &opts).map_err(|e| ApiError::input(&e))?;
            if let (Some(r), Some(up)) = (&rgb, &req.rgb) {
                check_pair(Path::new(&up.name), r, Path::new(&depth_up.name), &depth).map_err(|e| ApiError::input(&e))?;
            }
            Ok((rgb, depth))
        })?;
        let out_hw = o.original_size.then_some((depth.height, depth.width));
        let popts = PredictOptions { output_hw: out_hw, score_thresh: o.score_thresh, nms_thresh: o.nms_thresh };
        let label = req.rgb.as_ref().unwrap_or(depth_up).name.clone();
        let mut pred = self
            .predictor
            .predict_with(rgb.as_ref(), Some(&depth), &popts, &mut Trace::off(), &mut timer)
            .map_err(|e| ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "inference_failed", format!("{:#}", e.context(format!("inference on {label} failed")))))?;
        if let Some(fg) = &self.cgnet {
            timer
                .time("cgnet", || fg.filter_demo(&mut pred.instances, &pred.input))
                .map_err(|e| ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "inference_failed", format!("CG-Net on {label} failed: {e:#}")))?;
        }
        // Plane and 3-D as `uoais infer` does them: on the depth where it is in the masks' frame.
        let depth_mm = ((depth.height, depth.width) == pred.instances.image_size).then_some(depth.mm.as_slice());
        let mut table_plane = None;
        if o.plane_filter {
            let (Some(k), Some(d)) = (&o.intrinsics, depth_mm) else {
                return Err(ApiError::bad_request(
                    "bad_option",
                    "plane_filter needs intrinsics (fx,fy,cx,cy) and results at the input size (original_size=true)",
                ));
            };
            let opts = uoais::scene::PlaneOptions::default();
            table_plane = timer.time("plane", || uoais::scene::table_plane_filter(&mut pred.instances, d, k, &opts));
        }
        let encode = Instant::now();
        let mut record = output::from_instances(&label, &pred.instances);
        record.occlusion_graph = Some(timer.time("graph", || uoais::scene::graph_of_frame(&pred.instances, Some(&depth), &Default::default())));
        if let Some(k) = &o.intrinsics {
            let instances = uoais::scene::instance_geometry(&pred.instances, depth_mm, Some(k));
            record.geometry = Some(uoais::scene::SceneGeometry { intrinsics: *k, instances, table_plane });
        }
        let mut json = record.to_json_string().map_err(|e| ApiError::internal(format!("{e:#}")))?;
        if o.vis {
            let original = o.original_size.then_some((rgb.as_ref(), Some(&depth)));
            let png = pred
                .visualization(original)
                .and_then(|img| output::encode_png(&img))
                .map_err(|e| ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "inference_failed", format!("visualisation of {label} failed: {e:#}")))?;
            // The record is a JSON object: the PNG goes in as one more key, the rest unchanged.
            json.pop();
            json.push_str(",\"vis_png\":\"");
            json.push_str(&base64::engine::general_purpose::STANDARD.encode(png));
            json.push_str("\"}");
        }
        let mut stages = timer.entries().to_vec();
        stages.push(("encode", encode.elapsed()));
        Ok(SegmentOutput { json, stages })
    }
}
