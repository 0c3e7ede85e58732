//! The service's error answers: a status and `{"error": code, "detail": message}`.

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use std::path::Path;
use uoais::InputError;

/// An error answer. `code` is a stable machine-readable word; `detail` the human message, worded
/// as `uoais infer` words it.
#[derive(Debug, Clone, PartialEq)]
pub struct ApiError {
    pub status: StatusCode,
    pub code: &'static str,
    pub detail: String,
    /// Seconds for `Retry-After` (503 only).
    pub retry_after: Option<u64>,
}

impl ApiError {
    pub fn new(status: StatusCode, code: &'static str, detail: impl Into<String>) -> ApiError {
        ApiError { status, code, detail: detail.into(), retry_after: None }
    }

    pub fn bad_request(code: &'static str, detail: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::BAD_REQUEST, code, detail)
    }

    pub fn internal(detail: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", detail)
    }

    /// An input reader's error: the library's message, with the command-line flags it names
    /// spelled as this service's options (`--depth-scale` → `depth_scale`).
    pub fn input(e: &InputError) -> ApiError {
        let code = match e {
            InputError::Io { .. } => "unreadable_input",
            InputError::Decode { .. } => "corrupt_image",
            InputError::Unsupported { .. } => "unsupported_format",
            InputError::EightBitDepth { .. } => "depth_8bit",
            InputError::LooksLikeMetres { .. } => "depth_units",
            InputError::AllInvalid { .. } => "depth_empty",
            InputError::NonFinite { .. } => "depth_non_finite",
            InputError::SizeMismatch { .. } => "size_mismatch",
            InputError::ImplausibleDepth { .. } => "depth_implausible",
            InputError::DepthAsColour { .. } => "depth_as_colour",
        };
        let mut detail = e
            .to_string()
            .replace("--depth-scale 1000", "depth_scale=1000")
            .replace("--depth-scale", "depth_scale")
            .replace("--accept-depth", "accept_depth=true")
            .replace("--rgb", "`rgb`")
            .replace("--depth", "`depth`");
        if matches!(e, InputError::NonFinite { .. }) {
            // `uoais infer` appends its flag here; this is the service's spelling of it.
            detail += " (nan_as_invalid=true)";
        }
        ApiError::bad_request(code, detail)
    }

    /// The JSON body.
    pub fn body(&self) -> String {
        serde_json::json!({ "error": self.code, "detail": self.detail }).to_string()
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {}: {}", self.status.as_u16(), self.code, self.detail)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut r = (self.status, [(header::CONTENT_TYPE, "application/json")], self.body()).into_response();
        if let Some(s) = self.retry_after {
            r.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        if self.status == StatusCode::UNAUTHORIZED {
            r.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        r
    }
}

/// How an upload is named in messages: its file name (no folders), else the part's name.
pub fn upload_label(part: &str, file_name: Option<&str>) -> String {
    let name = file_name.and_then(|f| Path::new(f).file_name()).and_then(|n| n.to_str()).filter(|n| !n.is_empty());
    let mut s = name.unwrap_or(part).to_string();
    if s.len() > 200 {
        let mut cut = 200;
        while !s.is_char_boundary(cut) {
            cut -= 1;
        }
        s.truncate(cut);
    }
    s
}
