//! `uoais serve` on the loopback: the answers are the files `uoais infer` writes, bad input is a
//! 4xx with the CLI's words, concurrent clients mixing both, a full queue (503), a panicking
//! worker (500, replaced), the request timeout (504), graceful shutdown (in process and by
//! SIGTERM), the bearer token, the model and metrics endpoints.
//!
//! Every server binds 127.0.0.1 port 0; every loop is bounded in count and time.

use base64::Engine as _;
use sha2::{Digest, Sha256};
use std::io::{BufRead, BufReader, Read};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};
use uoais_dev::fixture::test_fixture_dir;
use uoais_dev::http::{get, post_multipart, request, Part, Response};
use uoais_serve::{ApiError, RunningServer, SegmentOutput, SegmentRequest, Segmenter, ServeOptions};

fn tiny() -> PathBuf {
    test_fixture_dir("tiny_rgbd")
}

fn osd_sample() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/osd_sample")
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// `uoais infer` on one pair with the tiny model: (JSON text, PNG bytes unless --no-vis).
fn infer(rgb: &Path, depth: &Path, extra: &[&str]) -> (String, Option<Vec<u8>>) {
    let out = tempfile::tempdir().unwrap();
    let t = tiny();
    let o = Command::new(env!("CARGO_BIN_EXE_uoais"))
        .args(["infer", "--threads", "2", "--config", s(&t.join("config.yaml")), "--weights", s(&t.join("model_final.pth"))])
        .args(["--rgb", s(rgb), "--depth", s(depth), "--out", s(out.path())])
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "infer failed: {}", String::from_utf8_lossy(&o.stderr));
    let stem = rgb.file_stem().unwrap().to_str().unwrap();
    let json = std::fs::read_to_string(out.path().join(format!("{stem}.json"))).unwrap();
    let png = out.path().join(format!("{stem}.png"));
    (json, png.is_file().then(|| read(&png)))
}

/// `uoais serve` as a child process with the tiny model.
struct Served {
    child: Child,
    addr: SocketAddr,
}

impl Served {
    fn start(extra: &[&str]) -> Served {
        let t = tiny();
        Served::start_model(&["--config", s(&t.join("config.yaml")), "--weights", s(&t.join("model_final.pth"))], extra)
    }

    /// `model`: the model flags (none: the shipped model).
    fn start_model(model: &[&str], extra: &[&str]) -> Served {
        let mut child = Command::new(env!("CARGO_BIN_EXE_uoais"))
            .args(["serve", "--threads", "2"])
            .args(model)
            .args(["--addr", "127.0.0.1:0"])
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("cannot start uoais serve");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        let addr = line.split("http://").nth(1).and_then(|r| r.split_whitespace().next()).and_then(|a| a.parse().ok());
        let Some(addr) = addr else {
            let _ = child.kill();
            let mut err = String::new();
            let _ = child.stderr.take().unwrap().read_to_string(&mut err);
            panic!("uoais serve did not print its address: {line:?}; stderr: {err}");
        };
        Served { child, addr }
    }

    /// SIGTERM, then waits (at most 60 s) for the exit: (success, stderr).
    fn terminate(mut self) -> (bool, String) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let deadline = Instant::now() + Duration::from_secs(60);
        let status = loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                break st;
            }
            assert!(Instant::now() < deadline, "uoais serve did not stop within 60 s of SIGTERM");
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut err = String::new();
        let _ = self.child.stderr.take().unwrap().read_to_string(&mut err);
        (status.success(), err)
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn tiny_parts() -> Vec<Part> {
    let t = tiny();
    vec![Part::file("rgb", "rgb.png", read(&t.join("rgb.png"))), Part::file("depth", "depth.png", read(&t.join("depth.png")))]
}

fn segment(addr: SocketAddr, parts: &[Part]) -> Response {
    post_multipart(addr, "/v1/segment", parts, &[]).expect("POST /v1/segment")
}

/// The value of the sample `name` (with its labels, e.g. `x{a="b"}`) in `/metrics`.
fn metric(addr: SocketAddr, name: &str, headers: &[(&str, &str)]) -> f64 {
    let r = get(addr, "/metrics", headers).unwrap();
    assert_eq!(r.status, 200, "{}", r.text());
    r.text()
        .lines()
        .find_map(|l| l.strip_prefix(name).and_then(|rest| rest.strip_prefix(' ')).map(|v| v.trim().parse().unwrap()))
        .unwrap_or(0.0)
}

fn wait_until(what: &str, timeout: Duration, mut cond: impl FnMut() -> bool) {
    let deadline = Instant::now() + timeout;
    while !cond() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A 4xx JSON error of `code` whose detail holds every needle.
fn assert_error(r: &Response, status: u16, code: &str, needles: &[&str]) {
    assert_eq!(r.status, status, "{}", r.text());
    assert_eq!(r.header("content-type"), Some("application/json"));
    let j = r.json();
    assert_eq!(j["error"], code, "{j}");
    let detail = j["detail"].as_str().unwrap();
    for n in needles {
        assert!(detail.contains(n), "detail lacks {n:?}: {detail}");
    }
}

#[test]
fn segment_answers_exactly_what_infer_writes() {
    let t = tiny();
    let server = Served::start(&[]);
    let (json, png) = infer(&t.join("rgb.png"), &t.join("depth.png"), &[]);
    let r = segment(server.addr, &tiny_parts());
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.header("content-type"), Some("application/json"));
    assert_eq!(r.text(), json, "HTTP answer differs from infer's JSON");

    // Per-request thresholds answer what a model loaded with them (infer's flags) writes, as
    // form fields and as query parameters alike.
    let (json_t, _) = infer(&t.join("rgb.png"), &t.join("depth.png"), &["--score-thresh", "0.2", "--nms-thresh", "0.3"]);
    let mut parts = tiny_parts();
    parts.extend([Part::text("score_thresh", "0.2"), Part::text("nms_thresh", "0.3")]);
    assert_eq!(segment(server.addr, &parts).text(), json_t);
    let r = post_multipart(server.addr, "/v1/segment?score_thresh=0.2&nms_thresh=0.3", &tiny_parts(), &[]).unwrap();
    assert_eq!(r.text(), json_t);

    // vis=true: the same record plus the PNG infer writes, base64.
    let mut parts = tiny_parts();
    parts.push(Part::text("vis", "true"));
    let r = segment(server.addr, &parts);
    assert_eq!(r.status, 200);
    let mut j = r.json();
    let vis = j.as_object_mut().unwrap().remove("vis_png").expect("vis_png");
    let vis = base64::engine::general_purpose::STANDARD.decode(vis.as_str().unwrap()).unwrap();
    assert_eq!(Some(vis), png, "vis_png differs from infer's PNG");
    assert_eq!(j, serde_json::from_str::<serde_json::Value>(&json).unwrap());

    // A real OSD frame at its own resolution (infer --original-size).
    let (rgb, depth) = (osd_sample().join("image_color/learn6.png"), osd_sample().join("disparity/learn6.png"));
    let (json_o, _) = infer(&rgb, &depth, &["--original-size", "--no-vis"]);
    let parts = vec![
        Part::file("rgb", "learn6.png", read(&rgb)),
        Part::file("depth", "learn6_depth.png", read(&depth)),
        Part::text("original_size", "true"),
    ];
    assert_eq!(segment(server.addr, &parts).text(), json_o);
    let (ok, err) = server.terminate();
    assert!(ok, "serve exited with an error: {err}");
}

#[test]
fn model_health_and_metrics_endpoints() {
    let server = Served::start(&["--workers", "2", "--queue", "3"]);
    let r = get(server.addr, "/healthz", &[]).unwrap();
    assert_eq!((r.status, r.json()["status"].as_str()), (200, Some("ok")));

    let m = get(server.addr, "/v1/model", &[]).unwrap().json();
    let weights = tiny().join("model_final.pth");
    let sha: String = Sha256::digest(read(&weights)).iter().map(|b| format!("{b:02x}")).collect();
    assert_eq!(m["weights"]["sha256"], sha);
    assert_eq!(m["weights"]["file"], "model_final.pth");
    assert!(m["config"].as_str().unwrap().ends_with("config.yaml"));
    assert_eq!((m["input_size"]["width"].as_u64(), m["input_size"]["height"].as_u64()), (Some(640), Some(480)));
    assert_eq!(m["layout"], "rgbd");
    assert_eq!((m["score_thresh"].as_f64(), m["server"]["workers"].as_u64(), m["server"]["queue"].as_u64()), (Some(0.5), Some(2), Some(3)));

    assert_eq!(segment(server.addr, &tiny_parts()).status, 200);
    assert_eq!(segment(server.addr, &tiny_parts()[..1]).status, 400);
    let text = get(server.addr, "/metrics", &[]).unwrap().text();
    for needle in [
        "# TYPE uoais_requests_total counter",
        "uoais_requests_total{endpoint=\"/v1/segment\",status=\"200\"} 1",
        "uoais_requests_total{endpoint=\"/v1/segment\",status=\"400\"} 1",
        "uoais_requests_total{endpoint=\"/v1/model\",status=\"200\"} 1",
        "# TYPE uoais_segment_duration_seconds histogram",
        "uoais_segment_duration_seconds_bucket{le=\"+Inf\"} 2",
        "uoais_segment_duration_seconds_count 2",
        "uoais_model_stage_seconds_count{stage=\"backbone+FPN\"} 1",
        "uoais_model_stage_seconds_count{stage=\"decode\"} 1",
        "uoais_queue_depth 0",
        "uoais_queue_capacity 3",
        "uoais_workers 2",
        "uoais_worker_restarts_total 0",
    ] {
        assert!(text.contains(needle), "/metrics lacks {needle:?}:\n{text}");
    }
    let r = get(server.addr, "/v2/nothing", &[]).unwrap();
    assert_error(&r, 404, "not_found", &["/v2/nothing"]);
    let r = request(server.addr, "DELETE", "/v1/model", &[], &[], Duration::from_secs(10)).unwrap();
    assert_error(&r, 405, "method_not_allowed", &["DELETE"]);
}

#[test]
fn without_model_flags_the_service_runs_the_shipped_model() {
    let server = Served::start_model(&[], &[]);
    let m = get(server.addr, "/v1/model", &[]).unwrap().json();
    let sha: String = Sha256::digest(uoais::DEFAULT_MODEL.weights()).iter().map(|b| format!("{b:02x}")).collect();
    assert_eq!(m["weights"]["sha256"], sha);
    assert_eq!(m["weights"]["shipped"], uoais::DEFAULT_MODEL.name);
    assert_eq!(m["layout"], "depth");
    assert_eq!((m["input_size"]["width"].as_u64(), m["input_size"]["height"].as_u64()), (Some(320), Some(240)));
    assert_eq!(segment(server.addr, &tiny_parts()).status, 200, "colour + depth to a depth-only model");
    // The geometry section and the table-plane filter of `uoais infer --intrinsics --plane-filter`.
    let mut parts = tiny_parts();
    parts.extend([Part::text("intrinsics", "615,615,320,240"), Part::text("plane_filter", "true")]);
    let r = segment(server.addr, &parts);
    assert_eq!(r.status, 200, "{}", r.text());
    let plane = &r.json()["geometry"]["table_plane"];
    assert!(plane["normal"].as_array().is_some_and(|n| n.len() == 3), "{plane}");
    let r = segment(server.addr, &[tiny_parts(), vec![Part::text("plane_filter", "true")]].concat());
    assert_error(&r, 400, "bad_option", &["plane_filter needs intrinsics"]);
    let (ok, err) = server.terminate();
    assert!(ok && err.contains("shipped model"), "{err}");
}

/// A depth map as `.npy` float32 (H×W).
fn npy_f32(h: usize, w: usize, v: f32) -> Vec<u8> {
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({h}, {w}), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend_from_slice(&(header.len() as u16).to_le_bytes());
    b.extend_from_slice(header.as_bytes());
    for _ in 0..h * w {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b
}

fn png_bytes(img: image::DynamicImage) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

/// One kind of request of the concurrency test: its parts, and what must come back.
struct Case {
    parts: Vec<Part>,
    query: &'static str,
    /// None: 200 with the infer JSON; Some: (status, code, detail needles).
    error: Option<(u16, &'static str, Vec<&'static str>)>,
}

fn cases() -> Vec<Case> {
    let good = tiny_parts();
    let (rgb, depth) = (good[0].clone(), good[1].clone());
    let depth8 = png_bytes(image::DynamicImage::ImageLuma8(image::GrayImage::from_pixel(640, 480, image::Luma([90]))));
    // A plausible depth ramp (flat depth is refused before the sizes are compared).
    let small16 = png_bytes(image::DynamicImage::ImageLuma16(image::ImageBuffer::from_fn(320, 240, |x, y| image::Luma([500 + x as u16 + y as u16]))));
    let flat16 = png_bytes(image::DynamicImage::ImageLuma16(image::ImageBuffer::from_pixel(640, 480, image::Luma([800u16]))));
    let metres = npy_f32(480, 640, 0.8);
    let nan = {
        let mut b = npy_f32(480, 640, 800.0);
        let n = b.len();
        b[n - 4..].copy_from_slice(&f32::NAN.to_le_bytes());
        b
    };
    let c = |parts: Vec<Part>, error: Option<(u16, &'static str, Vec<&'static str>)>| Case { parts, query: "", error };
    vec![
        c(good.clone(), None),
        c(vec![Part::file("rgb", "broken.png", b"\x89PNG\r\n\x1a\n not really".to_vec()), depth.clone()], Some((400, "corrupt_image", vec!["broken.png: not a readable image"]))),
        c(good.clone(), None),
        c(vec![rgb.clone(), Part::file("depth", "d8.png", depth8)], Some((400, "depth_8bit", vec!["d8.png: 8-bit depth image; expected 16-bit depth in millimetres (use depth_scale to accept it)"]))),
        c(vec![rgb.clone(), Part::file("depth", "m.npy", metres)], Some((400, "depth_units", vec!["m.npy: all valid depth values are below 20", "this looks like metres", "depth_scale=1000"]))),
        c(good.clone(), None),
        c(vec![rgb.clone(), Part::file("depth", "flat.png", flat16)], Some((400, "depth_implausible", vec!["flat.png", "the depth is flat", "accept_depth=true"]))),
        c(vec![rgb.clone(), Part::file("depth", "small.png", small16)], Some((400, "size_mismatch", vec!["colour image rgb.png is 640x480 but depth image small.png is 320x240; they must be the same size"]))),
        c(vec![rgb.clone(), Part::file("depth", "nan.npy", nan)], Some((400, "depth_non_finite", vec!["nan.npy: 1 depth values are NaN or infinite", "nan_as_invalid=true"]))),
        c(good.clone(), None),
        c(vec![rgb.clone()], Some((400, "missing_part", vec!["missing part `depth`"]))),
        c(vec![depth.clone()], Some((400, "missing_part", vec!["needs a colour image: give the `rgb` part"]))),
        c(good.clone(), None),
        Case { parts: good.clone(), query: "?score_thresh=1.5", error: Some((400, "bad_option", vec!["the score threshold must be within [0, 1], got 1.5"])) },
        c(vec![rgb.clone(), depth.clone(), Part::text("colour", "1")], Some((400, "unknown_part", vec!["unknown part `colour`"]))),
        c(vec![rgb.clone(), Part::file("depth", "big.png", vec![7u8; 2_500_000])], Some((413, "too_large", vec!["larger than the limit of 2097152 bytes"]))),
        c(good, None),
    ]
}

#[test]
fn concurrent_clients_mixing_good_and_bad_inputs() {
    const CLIENTS: usize = 8;
    const REQUESTS: usize = 25;
    let t = tiny();
    let (expected, _) = infer(&t.join("rgb.png"), &t.join("depth.png"), &["--no-vis"]);
    // Room for every client at once: no 503 in this test.
    let server = Served::start(&["--workers", "2", "--queue", "6", "--max-body-mb", "2"]);
    let addr = server.addr;
    let cases = Arc::new(cases());
    let goods = Arc::new(AtomicUsize::new(0));
    let start = Instant::now();
    let clients: Vec<_> = (0..CLIENTS)
        .map(|c| {
            let (cases, expected, goods) = (cases.clone(), expected.clone(), goods.clone());
            std::thread::spawn(move || {
                for i in 0..REQUESTS {
                    let case = &cases[(c * 7 + i) % cases.len()];
                    let r = post_multipart(addr, &format!("/v1/segment{}", case.query), &case.parts, &[])
                        .unwrap_or_else(|e| panic!("client {c} request {i}: {e}"));
                    match &case.error {
                        None => {
                            assert_eq!(r.status, 200, "client {c} request {i}: {}", r.text());
                            assert_eq!(r.text(), expected, "client {c} request {i}: wrong answer");
                            goods.fetch_add(1, Ordering::Relaxed);
                        }
                        Some((status, code, needles)) => assert_error(&r, *status, code, needles),
                    }
                }
            })
        })
        .collect();
    for c in clients {
        c.join().expect("a client failed");
    }
    let goods = goods.load(Ordering::Relaxed);
    println!("{} requests ({goods} good) in {:.1} s", CLIENTS * REQUESTS, start.elapsed().as_secs_f64());
    assert!(goods >= CLIENTS * REQUESTS / 5, "too few good requests ({goods}) to mean anything");
    assert_eq!(get(addr, "/healthz", &[]).unwrap().status, 200);
    assert_eq!(segment(addr, &tiny_parts()).text(), expected);
    assert_eq!(metric(addr, "uoais_requests_total{endpoint=\"/v1/segment\",status=\"200\"}", &[]) as usize, goods + 1);
    assert_eq!(metric(addr, "uoais_requests_total{endpoint=\"/v1/segment\",status=\"500\"}", &[]), 0.0);
    assert_eq!(metric(addr, "uoais_requests_total{endpoint=\"/v1/segment\",status=\"503\"}", &[]), 0.0);
    assert_eq!(metric(addr, "uoais_worker_restarts_total", &[]), 0.0);
    assert_eq!(metric(addr, "uoais_requests_in_flight", &[]), 0.0);
    assert_eq!(metric(addr, "uoais_queue_depth", &[]), 0.0);
    let (ok, err) = server.terminate();
    assert!(ok, "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn token_is_enforced_when_set() {
    let dir = tempfile::tempdir().unwrap();
    let token_file = dir.path().join("token");
    std::fs::write(&token_file, "s3cret-token\n").unwrap();
    let server = Served::start(&["--token-file", s(&token_file)]);
    let a = server.addr;
    let good = [("Authorization", "Bearer s3cret-token")];
    let wrong = [("Authorization", "Bearer s3cret-tokem")];
    for path in ["/v1/model", "/metrics"] {
        let r = get(a, path, &[]).unwrap();
        assert_error(&r, 401, "unauthorized", &["Authorization: Bearer"]);
        assert_eq!(r.header("www-authenticate"), Some("Bearer"));
        assert_error(&get(a, path, &wrong).unwrap(), 401, "unauthorized", &["wrong"]);
        assert_eq!(get(a, path, &good).unwrap().status, 200);
    }
    assert_error(&segment(a, &tiny_parts()), 401, "unauthorized", &[]);
    assert_eq!(post_multipart(a, "/v1/segment", &tiny_parts(), &good).unwrap().status, 200);
    // The liveness probe stays open.
    assert_eq!(get(a, "/healthz", &[]).unwrap().status, 200);
    assert_eq!(get(a, "/v1/model", &good).unwrap().json()["server"]["token_required"], true);
}

#[test]
fn bad_serve_flags_fail_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty");
    std::fs::write(&empty, "\n").unwrap();
    let t = tiny();
    let run = |args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_uoais"))
            .args(["serve", "--config", s(&t.join("config.yaml")), "--addr", "127.0.0.1:0"])
            .args(args)
            .stdin(Stdio::null())
            .output()
            .unwrap();
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let w = t.join("model_final.pth");
    assert!(run(&["--weights", s(&w), "--workers", "0"]).contains("--workers must be at least 1"));
    assert!(run(&["--weights", s(&w), "--token-file", s(&empty)]).contains("is empty"));
    assert!(run(&["--weights", "/nonexistent/model.pth"]).contains("/nonexistent/model.pth does not exist"));
    assert!(run(&["--weights", s(&w), "--timeout", "0"]).contains("--timeout must be a positive number"));
}

#[test]
fn sigterm_lets_the_request_in_flight_finish() {
    // A larger frame keeps the request in flight long enough to be seen; retried a few times
    // in case it finishes before the poll sees it.
    let (rgb, depth) = (osd_sample().join("image_color/test42.png"), osd_sample().join("disparity/test42.png"));
    let parts = vec![Part::file("rgb", "test42.png", read(&rgb)), Part::file("depth", "test42_d.png", read(&depth)), Part::text("vis", "true")];
    for attempt in 0..5 {
        let server = Served::start(&[]);
        let addr = server.addr;
        let p = parts.clone();
        let client = std::thread::spawn(move || post_multipart(addr, "/v1/segment", &p, &[]).unwrap());
        let deadline = Instant::now() + Duration::from_secs(30);
        let mut seen = false;
        while !client.is_finished() && Instant::now() < deadline {
            if metric(addr, "uoais_workers_busy", &[]) >= 1.0 {
                seen = true;
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        if !seen {
            println!("attempt {attempt}: the request finished before it was seen in flight");
            let _ = client.join();
            continue;
        }
        let (ok, err) = server.terminate();
        let r = client.join().unwrap();
        assert_eq!(r.status, 200, "{}", r.text());
        assert!(r.json()["instances"].is_array());
        assert!(ok, "serve exited with an error: {err}");
        assert!(err.contains("shutting down") && err.contains("stopped"), "{err}");
        // New connections are refused once it has stopped.
        assert!(get(addr, "/healthz", &[]).is_err());
        return;
    }
    panic!("the request was never seen in flight in 5 attempts");
}

/// A stand-in model: blocks while the gate is shut, panics on `panic.png`, answers
/// `{"image": NAME}`.
#[derive(Default)]
struct Gated {
    shut: Mutex<bool>,
    opened: Condvar,
    entered: AtomicUsize,
}

impl Gated {
    fn shut() -> Arc<Gated> {
        let g = Arc::new(Gated::default());
        *g.shut.lock().unwrap() = true;
        g
    }

    fn open(&self) {
        *self.shut.lock().unwrap() = false;
        self.opened.notify_all();
    }
}

struct Stand(Arc<Gated>);

impl Segmenter for Stand {
    fn segment(&self, req: &SegmentRequest) -> Result<SegmentOutput, ApiError> {
        let name = req.rgb.as_ref().map(|u| u.name.clone()).unwrap_or_default();
        if name == "panic.png" {
            panic!("deliberate test panic");
        }
        self.0.entered.fetch_add(1, Ordering::SeqCst);
        let shut = self.0.shut.lock().unwrap();
        let (_shut, timeout) = self.0.opened.wait_timeout_while(shut, Duration::from_secs(30), |s| *s).unwrap();
        assert!(!timeout.timed_out(), "the test never opened the gate");
        Ok(SegmentOutput { json: serde_json::json!({ "image": name }).to_string(), stages: vec![("stand-in", Duration::from_millis(1))] })
    }

    fn info(&self) -> serde_json::Value {
        serde_json::json!({ "config": "stand-in" })
    }
}

fn stand_in(gate: &Arc<Gated>, workers: usize, queue: usize, timeout: Duration) -> RunningServer {
    let opts = ServeOptions { workers, queue, request_timeout: timeout, ..ServeOptions::default() };
    RunningServer::start("127.0.0.1:0".parse().unwrap(), Arc::new(Stand(gate.clone())), opts).unwrap()
}

fn named(name: &str) -> Vec<Part> {
    vec![Part::file("rgb", name, vec![1]), Part::file("depth", "d.png", vec![1])]
}

#[test]
fn full_queue_answers_503_with_retry_after() {
    let gate = Gated::shut();
    let server = stand_in(&gate, 1, 1, Duration::from_secs(30));
    let a = server.addr;
    let first = std::thread::spawn(move || segment(a, &named("one.png")));
    wait_until("the first request to run", Duration::from_secs(10), || gate.entered.load(Ordering::SeqCst) == 1);
    let second = std::thread::spawn(move || segment(a, &named("two.png")));
    wait_until("the second request to queue", Duration::from_secs(10), || metric(a, "uoais_queue_depth", &[]) == 1.0);
    let r = segment(a, &named("three.png"));
    assert_error(&r, 503, "queue_full", &["busy"]);
    let retry: u64 = r.header("retry-after").expect("Retry-After").parse().unwrap();
    assert!(retry >= 1);
    gate.open();
    assert_eq!(first.join().unwrap().json()["image"], "one.png");
    assert_eq!(second.join().unwrap().json()["image"], "two.png");
    // Room again once they are done.
    assert_eq!(segment(a, &named("four.png")).status, 200);
    assert_eq!(metric(a, "uoais_requests_total{endpoint=\"/v1/segment\",status=\"503\"}", &[]), 1.0);
    server.shutdown().unwrap();
}

#[test]
fn a_panicking_worker_answers_500_and_is_replaced() {
    let gate = Gated::shut();
    gate.open();
    let server = stand_in(&gate, 1, 2, Duration::from_secs(30));
    let a = server.addr;
    for round in 1..=2 {
        let r = segment(a, &named("panic.png"));
        assert_error(&r, 500, "internal", &["deliberate test panic", "replaced"]);
        // The single worker was replaced: the next request is answered.
        let r = segment(a, &named("fine.png"));
        assert_eq!((r.status, r.json()["image"].as_str()), (200, Some("fine.png")), "round {round}");
        assert_eq!(metric(a, "uoais_worker_restarts_total", &[]), round as f64);
    }
    assert_eq!(metric(a, "uoais_workers_busy", &[]), 0.0);
    assert_eq!(get(a, "/healthz", &[]).unwrap().status, 200);
    server.shutdown().unwrap();
}

#[test]
fn a_request_past_the_timeout_is_a_504() {
    let gate = Gated::shut();
    let server = stand_in(&gate, 1, 2, Duration::from_millis(300));
    let a = server.addr;
    let r = segment(a, &named("slow.png"));
    assert_error(&r, 504, "timeout", &["0.3 s"]);
    // Queued behind the stuck one, this one times out unrun and is dropped.
    let r = segment(a, &named("queued.png"));
    assert_eq!(r.status, 504);
    gate.open();
    wait_until("the abandoned job to be dropped", Duration::from_secs(10), || metric(a, "uoais_jobs_abandoned_total", &[]) == 1.0);
    assert_eq!(segment(a, &named("quick.png")).status, 200);
    server.shutdown().unwrap();
}

#[test]
fn shutdown_drains_in_flight_requests_and_refuses_new_ones() {
    let gate = Gated::shut();
    let mut server = stand_in(&gate, 1, 2, Duration::from_secs(30));
    let a = server.addr;
    let running = std::thread::spawn(move || segment(a, &named("running.png")));
    wait_until("the first request to run", Duration::from_secs(10), || gate.entered.load(Ordering::SeqCst) == 1);
    let queued = std::thread::spawn(move || segment(a, &named("queued.png")));
    wait_until("the second request to queue", Duration::from_secs(10), || metric(a, "uoais_queue_depth", &[]) == 1.0);
    server.begin_shutdown();
    wait_until("new connections to be refused", Duration::from_secs(10), || get(a, "/healthz", &[]).is_err());
    gate.open();
    assert_eq!(running.join().unwrap().json()["image"], "running.png");
    assert_eq!(queued.join().unwrap().json()["image"], "queued.png");
    let t = Instant::now();
    server.shutdown().unwrap();
    assert!(t.elapsed() < Duration::from_secs(10), "shutdown took {:?}", t.elapsed());
}
