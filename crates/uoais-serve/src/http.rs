//! The routes, the request parsing and the two middlewares (bearer token, metrics).

use crate::error::{upload_label, ApiError};
use crate::metrics::Metrics;
use crate::model::{SegmentOptions, SegmentRequest, Segmenter, Upload};
use crate::pool::{Pool, Refused};
use crate::server::ServeOptions;
use axum::extract::multipart::{Multipart, MultipartError, MultipartRejection};
use axum::extract::{DefaultBodyLimit, RawQuery, Request, State};
use axum::http::{header, Method, StatusCode, Uri};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::Router;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Instant;

/// The option names `/v1/segment` takes (form fields or query parameters).
pub const OPTIONS: [&str; 9] =
    ["score_thresh", "nms_thresh", "depth_scale", "nan_as_invalid", "accept_depth", "original_size", "vis", "intrinsics", "plane_filter"];
const ENDPOINTS: &str = "POST /v1/segment, GET /v1/model, GET /healthz, GET /metrics";

pub struct AppState {
    pub pool: Pool,
    pub segmenter: Arc<dyn Segmenter>,
    pub metrics: Arc<Metrics>,
    pub opts: ServeOptions,
}

pub fn router(st: Arc<AppState>) -> Router {
    let limit = st.opts.max_body_bytes;
    Router::new()
        .route("/v1/segment", post(segment))
        .route("/v1/model", get(model))
        .route("/metrics", get(metrics))
        .route_layer(middleware::from_fn_with_state(st.clone(), auth))
        .route("/healthz", get(healthz))
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(limit))
        .layer(middleware::from_fn_with_state(st.clone(), track))
        .with_state(st)
}

fn json(status: StatusCode, body: String) -> Response {
    (status, [(header::CONTENT_TYPE, "application/json")], body).into_response()
}

fn endpoint(path: &str) -> &'static str {
    match path {
        "/v1/segment" => "/v1/segment",
        "/v1/model" => "/v1/model",
        "/healthz" => "/healthz",
        "/metrics" => "/metrics",
        _ => "other",
    }
}

/// Counts every answer by endpoint and status.
async fn track(State(st): State<Arc<AppState>>, req: Request, next: Next) -> Response {
    let ep = endpoint(req.uri().path());
    let r = next.run(req).await;
    st.metrics.record_request(ep, r.status().as_u16());
    r
}

/// Byte-wise comparison in time independent of where the first difference lies.
fn same_secret(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

async fn auth(State(st): State<Arc<AppState>>, req: Request, next: Next) -> Response {
    let Some(token) = &st.opts.token else { return next.run(req).await };
    let given = req.headers().get(header::AUTHORIZATION).and_then(|v| v.to_str().ok()).and_then(|v| v.strip_prefix("Bearer "));
    match given {
        Some(g) if same_secret(g.trim().as_bytes(), token.as_bytes()) => next.run(req).await,
        Some(_) => ApiError::new(StatusCode::UNAUTHORIZED, "unauthorized", "the bearer token is wrong").into_response(),
        None => ApiError::new(
            StatusCode::UNAUTHORIZED,
            "unauthorized",
            "this server needs the header `Authorization: Bearer TOKEN` (the token of its --token-file)",
        )
        .into_response(),
    }
}

async fn healthz(State(st): State<Arc<AppState>>) -> Response {
    let m = &st.metrics;
    let body = serde_json::json!({
        "status": "ok",
        "workers": m.workers.load(Ordering::Relaxed),
        "busy": m.busy.load(Ordering::Relaxed).max(0),
        "queue_depth": m.queue_depth.load(Ordering::Relaxed).max(0),
    });
    json(StatusCode::OK, body.to_string())
}

async fn model(State(st): State<Arc<AppState>>) -> Response {
    let mut doc = st.segmenter.info();
    if let Some(o) = doc.as_object_mut() {
        o.insert(
            "server".into(),
            serde_json::json!({
                "workers": st.opts.workers.max(1),
                "queue": st.opts.queue,
                "request_timeout_s": st.opts.request_timeout.as_secs_f64(),
                "max_body_bytes": st.opts.max_body_bytes,
                "token_required": st.opts.token.is_some(),
            }),
        );
    }
    json(StatusCode::OK, doc.to_string())
}

async fn metrics(State(st): State<Arc<AppState>>) -> Response {
    (StatusCode::OK, [(header::CONTENT_TYPE, "text/plain; version=0.0.4")], st.metrics.render()).into_response()
}

async fn not_found(method: Method, uri: Uri) -> Response {
    ApiError::new(StatusCode::NOT_FOUND, "not_found", format!("no endpoint {method} {} (endpoints: {ENDPOINTS})", uri.path())).into_response()
}

async fn method_not_allowed(method: Method, uri: Uri) -> Response {
    ApiError::new(StatusCode::METHOD_NOT_ALLOWED, "method_not_allowed", format!("{method} is not allowed on {} (endpoints: {ENDPOINTS})", uri.path()))
        .into_response()
}

/// Decrements the in-flight gauge however the request ends (a client that leaves drops it).
struct InFlight<'a>(&'a Metrics, Instant);

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        self.0.in_flight.fetch_sub(1, Ordering::Relaxed);
        self.0.record_latency(self.1.elapsed());
    }
}

async fn segment(State(st): State<Arc<AppState>>, RawQuery(query): RawQuery, mp: Result<Multipart, MultipartRejection>) -> Response {
    st.metrics.in_flight.fetch_add(1, Ordering::Relaxed);
    let _guard = InFlight(&st.metrics, Instant::now());
    let timeout = st.opts.request_timeout;
    let answer = match tokio::time::timeout(timeout, segment_inner(&st, query, mp)).await {
        Ok(r) => r,
        Err(_) => Err(ApiError::new(
            StatusCode::GATEWAY_TIMEOUT,
            "timeout",
            format!("no answer within the request timeout of {} s (uoais serve --timeout)", timeout.as_secs_f64()),
        )),
    };
    match answer {
        Ok(body) => json(StatusCode::OK, body),
        Err(e) => e.into_response(),
    }
}

fn multipart_error(e: MultipartError, limit: usize) -> ApiError {
    if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
        too_large(limit)
    } else {
        ApiError::bad_request("bad_multipart", format!("malformed multipart/form-data body: {}", e.body_text()))
    }
}

fn too_large(limit: usize) -> ApiError {
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        "too_large",
        format!("the request body is larger than the limit of {limit} bytes (uoais serve --max-body-mb)"),
    )
}

/// The request of `POST /v1/segment` from its query and multipart body: the `rgb` and `depth`
/// uploads (bytes, not yet decoded) and the options, checked. Every malformed input is an
/// [`ApiError`] (4xx); nothing here panics (fuzzed: `fuzz/fuzz_targets/multipart.rs`).
pub async fn read_segment_request(query: Option<&str>, mp: Result<Multipart, MultipartRejection>, limit: usize) -> Result<SegmentRequest, ApiError> {
    let mut mp = mp.map_err(|r| {
        ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
            format!("POST /v1/segment takes a multipart/form-data body with the parts `rgb` and `depth` ({})", r.body_text()),
        )
    })?;
    let mut options: Vec<(String, String)> = Vec::new();
    if let Some(q) = query.filter(|q| !q.is_empty()) {
        for pair in q.split('&').filter(|p| !p.is_empty()) {
            let (k, v) = pair.split_once('=').unwrap_or((pair, ""));
            options.push((percent_decode(k)?, percent_decode(v)?));
        }
    }
    let (mut rgb, mut depth) = (None, None);
    while let Some(field) = mp.next_field().await.map_err(|e| multipart_error(e, limit))? {
        let name = field.name().unwrap_or_default().to_string();
        match name.as_str() {
            "rgb" | "depth" => {
                let label = upload_label(&name, field.file_name());
                let bytes = field.bytes().await.map_err(|e| multipart_error(e, limit))?.to_vec();
                let slot = if name == "rgb" { &mut rgb } else { &mut depth };
                if slot.is_some() {
                    return Err(ApiError::bad_request("duplicate_part", format!("the part `{name}` is given twice")));
                }
                *slot = Some(Upload { name: label, bytes });
            }
            n if OPTIONS.contains(&n) => {
                let v = field.text().await.map_err(|e| multipart_error(e, limit))?;
                options.push((name, v));
            }
            other => {
                return Err(ApiError::bad_request(
                    "unknown_part",
                    format!("unknown part `{other}` (parts: rgb, depth, {})", OPTIONS.join(", ")),
                ))
            }
        }
    }
    Ok(SegmentRequest { rgb, depth, options: parse_options(&options)? })
}

async fn segment_inner(st: &AppState, query: Option<String>, mp: Result<Multipart, MultipartRejection>) -> Result<String, ApiError> {
    let request = read_segment_request(query.as_deref(), mp, st.opts.max_body_bytes).await?;
    let rx = st.pool.submit(request).map_err(|r| match r {
        Refused::Full => {
            let mut e = ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "queue_full",
                format!("all {} workers are busy and {} requests wait already; retry later", st.opts.workers.max(1), st.opts.queue),
            );
            e.retry_after = Some(st.metrics.mean_latency().map_or(1, |s| s.ceil().max(1.0) as u64));
            e
        }
        Refused::ShuttingDown => ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "shutting_down", "the server is shutting down"),
    })?;
    let out = rx.await.map_err(|_| ApiError::internal("the model worker dropped this request"))??;
    st.metrics.record_stages(&out.stages);
    Ok(out.json)
}

fn percent_decode(s: &str) -> Result<String, ApiError> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'+' => out.push(b' '),
            b'%' if i + 2 < b.len() => {
                let hex = std::str::from_utf8(&b[i + 1..i + 3]).ok().and_then(|h| u8::from_str_radix(h, 16).ok());
                let Some(v) = hex else { return Err(ApiError::bad_request("bad_option", format!("bad percent-encoding in the query: {s}"))) };
                out.push(v);
                i += 2;
            }
            c => out.push(c),
        }
        i += 1;
    }
    String::from_utf8(out).map_err(|_| ApiError::bad_request("bad_option", format!("the query is not UTF-8: {s}")))
}

fn parse_bool(key: &str, v: &str) -> Result<bool, ApiError> {
    match v.trim().to_ascii_lowercase().as_str() {
        "" | "1" | "true" | "yes" | "on" => Ok(true),
        "0" | "false" | "no" | "off" => Ok(false),
        _ => Err(ApiError::bad_request("bad_option", format!("{key} must be true or false, got '{v}'"))),
    }
}

fn parse_thresh(key: &str, what: &str, v: &str) -> Result<f32, ApiError> {
    let x: f32 = v.trim().parse().map_err(|_| ApiError::bad_request("bad_option", format!("{key} must be a number within [0, 1], got '{v}'")))?;
    if !(0.0..=1.0).contains(&x) {
        // `uoais infer`'s words for --score-thresh / --nms-thresh.
        return Err(ApiError::bad_request("bad_option", format!("the {what} must be within [0, 1], got {x}")));
    }
    Ok(x)
}

/// The options of one request (later values of a key win: form fields over query parameters).
pub fn parse_options(pairs: &[(String, String)]) -> Result<SegmentOptions, ApiError> {
    let mut o = SegmentOptions::default();
    for (k, v) in pairs {
        match k.as_str() {
            "score_thresh" => o.score_thresh = Some(parse_thresh(k, "score threshold", v)?),
            "nms_thresh" => o.nms_thresh = Some(parse_thresh(k, "NMS threshold", v)?),
            "depth_scale" => o.depth_scale = v.trim().parse().map_err(|e: String| ApiError::bad_request("bad_option", e))?,
            "nan_as_invalid" => o.nan_as_invalid = parse_bool(k, v)?,
            "accept_depth" => o.accept_depth = parse_bool(k, v)?,
            "original_size" => o.original_size = parse_bool(k, v)?,
            "vis" => o.vis = parse_bool(k, v)?,
            "intrinsics" => {
                o.intrinsics = Some(uoais::scene::Intrinsics::parse(v).map_err(|e| ApiError::bad_request("bad_option", format!("intrinsics: {e:#}")))?)
            }
            "plane_filter" => o.plane_filter = parse_bool(k, v)?,
            other => return Err(ApiError::bad_request("bad_option", format!("unknown option `{other}` (options: {})", OPTIONS.join(", ")))),
        }
    }
    Ok(o)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_parse_and_refuse_with_the_cli_words() {
        let p = |pairs: &[(&str, &str)]| parse_options(&pairs.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect::<Vec<_>>());
        let o = p(&[("score_thresh", "0.3"), ("vis", "true"), ("depth_scale", "1000")]).unwrap();
        assert_eq!(o.score_thresh, Some(0.3));
        assert!(o.vis);
        assert_eq!(o.depth_scale, uoais::DepthScale::Factor(1000.0));
        assert_eq!(p(&[("score_thresh", "1.5")]).unwrap_err().detail, "the score threshold must be within [0, 1], got 1.5");
        assert!(p(&[("depth_scale", "-1")]).unwrap_err().detail.contains("depth scale must be 'auto', a unit (mm, cm, m, 0.1mm) or a positive number"));
        assert!(p(&[("colour", "1")]).unwrap_err().detail.contains("unknown option `colour`"));
        assert!(p(&[("vis", "maybe")]).is_err());
        let o = p(&[("intrinsics", "615,615,320,240"), ("plane_filter", "true")]).unwrap();
        assert!(o.plane_filter && o.intrinsics.is_some_and(|k| k.fx == 615.0 && k.cy == 240.0));
        assert!(p(&[("intrinsics", "615,615")]).unwrap_err().detail.starts_with("intrinsics: "));
    }

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("a%20b+c").unwrap(), "a b c");
        assert_eq!(percent_decode("0.5").unwrap(), "0.5");
        assert!(percent_decode("%zz").is_err());
        assert!(percent_decode("%4").is_ok_and(|s| s == "%4"));
    }
}
