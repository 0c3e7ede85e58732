// The service's request reading (`POST /v1/segment`): the query string and the multipart body
// through axum's extractor and `read_segment_request`. Input: the query up to the first
// newline, then the body (boundary `uoais-fuzz-boundary`). Every refusal must be a 4xx.
#![no_main]
use axum::body::Body;
use axum::extract::{FromRequest, Multipart};
use axum::http::{header, Request};
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

const BOUNDARY: &str = "uoais-fuzz-boundary";
const LIMIT: usize = 1 << 20;

fn runtime() -> &'static tokio::runtime::Runtime {
    static RT: OnceLock<tokio::runtime::Runtime> = OnceLock::new();
    RT.get_or_init(|| tokio::runtime::Builder::new_current_thread().build().unwrap())
}

fuzz_target!(|data: &[u8]| {
    let (query, body) = match data.iter().position(|&b| b == b'\n') {
        Some(i) => (std::str::from_utf8(&data[..i]).ok(), &data[i + 1..]),
        None => (None, data),
    };
    runtime().block_on(async {
        let req = Request::builder()
            .method("POST")
            .uri("/v1/segment")
            .header(header::CONTENT_TYPE, format!("multipart/form-data; boundary={BOUNDARY}"))
            .body(Body::from(body.to_vec()))
            .unwrap();
        let mp = Multipart::from_request(req, &()).await;
        if let Err(e) = uoais_serve::http::read_segment_request(query, mp, LIMIT).await {
            assert!(e.status.is_client_error(), "{} {}: {}", e.status, e.code, e.detail);
        }
    });
});
