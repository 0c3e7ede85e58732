//! Bad input never panics: every loader gets truncated, bit-flipped and semantically mangled
//! versions of the fixture files and must answer `Ok` or an `Err` that names the file — never
//! a panic. Mutations are pseudo-random with fixed seeds, so a failure names a reproducible
//! case. Each test collects every panicking case and reports them all at once.

use serde_json::{json, Value};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use uoais_dev::fixture::test_fixture_dir;

// ---- harness ---------------------------------------------------------------------------------

/// SplitMix64: tiny, deterministic, good enough to pick cut points and bytes.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e3779b97f4a7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// Cases that panicked, with the panic message.
#[derive(Default)]
struct Panics {
    cases: Vec<String>,
    ran: usize,
    errors: usize,
}

impl Panics {
    /// Runs `f`; a panic is recorded under `label`, an `Err` must name `file` (when given).
    fn run<T, E: std::fmt::Debug>(&mut self, label: &str, file: Option<&Path>, f: impl FnOnce() -> Result<T, E>) -> Option<T> {
        self.ran += 1;
        match catch_unwind(AssertUnwindSafe(f)) {
            Ok(Ok(v)) => Some(v),
            Ok(Err(e)) => {
                self.errors += 1;
                let text = format!("{e:?}");
                if std::env::var_os("ROBUSTNESS_VERBOSE").is_some() {
                    println!("{label}: {}", text.lines().next().unwrap_or_default());
                }
                if let Some(file) = file {
                    let name = file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                    if !text.contains(&name) {
                        self.cases.push(format!("{label}: the error does not name {name}: {text}"));
                    }
                }
                None
            }
            Err(p) => {
                let msg = p.downcast_ref::<String>().cloned().or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default();
                self.cases.push(format!("{label}: PANIC {msg}"));
                None
            }
        }
    }

    fn finish(self, what: &str) {
        println!("{what}: {} cases, {} errors, {} problems", self.ran, self.errors, self.cases.len());
        assert!(self.cases.is_empty(), "{what}: {} of {} cases failed:\n{}", self.cases.len(), self.ran, self.cases.join("\n"));
    }
}

/// Byte-level mutants: truncations at `cuts` evenly spread points plus `flips` random damages
/// (1–4 flipped bytes, a run of 0xff, a deleted or duplicated span).
fn byte_mutants(bytes: &[u8], cuts: usize, flips: usize, seed: u64) -> Vec<(String, Vec<u8>)> {
    let mut rng = Rng(seed);
    let mut out = Vec::new();
    for k in 0..cuts {
        let at = bytes.len() * k / cuts.max(1);
        out.push((format!("truncated at {at}"), bytes[..at].to_vec()));
    }
    for _ in 0..flips {
        let mut b = bytes.to_vec();
        let at = rng.below(b.len());
        let label = match rng.below(4) {
            0 => {
                let n = 1 + rng.below(4);
                for _ in 0..n {
                    let i = rng.below(b.len());
                    b[i] ^= 1 << rng.below(8);
                }
                format!("{n} flipped bits near {at}")
            }
            1 => {
                let n = (1 + rng.below(16)).min(b.len() - at);
                b[at..at + n].fill(0xff);
                format!("{n} bytes of 0xff at {at}")
            }
            2 => {
                let n = (1 + rng.below(64)).min(b.len() - at);
                b.drain(at..at + n);
                format!("{n} bytes deleted at {at}")
            }
            _ => {
                let n = (1 + rng.below(64)).min(b.len() - at);
                let span: Vec<u8> = b[at..at + n].to_vec();
                b.splice(at..at, span);
                format!("{n} bytes duplicated at {at}")
            }
        };
        out.push((label, b));
    }
    out
}

/// Values that break assumptions about JSON fields.
fn nasty_values() -> Vec<Value> {
    vec![
        json!(-1),
        json!(0),
        json!(-2147483649i64),
        json!(4294967296u64),
        json!(18446744073709551615u64),
        json!(1e300),
        json!(-1e300),
        json!(0.5),
        json!("NaN"),
        json!("Infinity"),
        json!("x"),
        json!(""),
        json!("00"),
        json!("0000"),
        json!("\u{7f}\u{7f}"),
        json!(null),
        json!(true),
        json!([]),
        json!([4294967296u64, 4294967296u64]),
        json!([-1, -1]),
        json!([0, 0]),
        json!([1, 1]),
        json!({}),
        json!({"size": [4294967296u64, 4294967296u64], "counts": ""}),
        json!({"size": [4, 4], "counts": "00"}),
        json!({"size": [4, 4], "counts": [0, 0, 16]}),
        json!({"size": [4, 4], "counts": [4294967295u64, 4294967295u64]}),
        json!({"size": [3037000500u64, 3037000500u64], "counts": [0]}),
    ]
}

/// Every leaf (and container) path of a JSON value.
fn paths(v: &Value, prefix: &mut Vec<PathStep>, out: &mut Vec<Vec<PathStep>>) {
    out.push(prefix.clone());
    match v {
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                prefix.push(PathStep::Index(i));
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        Value::Object(m) => {
            for (k, x) in m {
                prefix.push(PathStep::Key(k.clone()));
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

#[derive(Clone, Debug)]
enum PathStep {
    Key(String),
    Index(usize),
}

/// The node at `path`, if an earlier replacement left it in place.
fn at_mut<'a>(v: &'a mut Value, path: &[PathStep]) -> Option<&'a mut Value> {
    path.iter().try_fold(v, |v, s| match s {
        PathStep::Key(k) => v.get_mut(k.as_str()),
        PathStep::Index(i) => v.get_mut(*i),
    })
}

/// Structured mutants: `n` copies, each with 1–3 random nodes replaced by a nasty value or
/// removed from their object.
fn json_mutants(v: &Value, n: usize, seed: u64) -> Vec<(String, Value)> {
    let mut rng = Rng(seed);
    let mut all = Vec::new();
    paths(v, &mut Vec::new(), &mut all);
    let nasty = nasty_values();
    (0..n)
        .map(|_| {
            let mut m = v.clone();
            let mut label = Vec::new();
            for _ in 0..1 + rng.below(3) {
                let p = rng.pick(&all).clone();
                if p.is_empty() {
                    continue;
                }
                if rng.below(5) == 0 {
                    if let (Some(PathStep::Key(k)), parent) = (p.last(), &p[..p.len() - 1]) {
                        if let Some(Value::Object(o)) = at_mut(&mut m, parent) {
                            o.remove(k);
                            label.push(format!("{p:?} removed"));
                            continue;
                        }
                    }
                }
                let x = rng.pick(&nasty).clone();
                if let Some(node) = at_mut(&mut m, &p) {
                    label.push(format!("{p:?} = {x}"));
                    *node = x;
                }
            }
            (label.join("; "), m)
        })
        .collect()
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

// ---- checkpoints -----------------------------------------------------------------------------

fn tiny_checkpoint() -> PathBuf {
    test_fixture_dir("tiny_rgbd").join("model_final.pth")
}

/// The records of a torch zip archive, in order.
fn zip_records(path: &Path) -> Vec<(String, Vec<u8>)> {
    use std::io::Read;
    let mut z = zip::ZipArchive::new(std::fs::File::open(path).unwrap()).unwrap();
    (0..z.len())
        .map(|i| {
            let mut f = z.by_index(i).unwrap();
            let mut b = Vec::new();
            f.read_to_end(&mut b).unwrap();
            (f.name().to_string(), b)
        })
        .collect()
}

fn write_zip(path: &Path, records: &[(String, Vec<u8>)]) {
    use std::io::Write;
    let mut w = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, bytes) in records {
        w.start_file(name.as_str(), opts).unwrap();
        w.write_all(bytes).unwrap();
    }
    w.finish().unwrap();
}

/// Offsets of the integer arguments (BININT1 `K`, BININT2 `M`, BININT `J`) of a pickle: the
/// sizes, strides, offsets and storage sizes of the tensors.
fn pickle_int_args(p: &[u8]) -> Vec<(usize, usize)> {
    // A rough scan: good enough to find mostly real opcodes in a torch pickle.
    let mut out = Vec::new();
    for i in 0..p.len().saturating_sub(5) {
        match p[i] {
            b'K' if p[i + 2] == b'K' || p[i + 2] == 0x86 || p[i + 2] == 0x85 || p[i + 2] == b't' => out.push((i + 1, 1)),
            b'M' if matches!(p[i + 3], b'K' | b'M' | 0x86 | 0x85 | b't' | b'J') => out.push((i + 1, 2)),
            b'J' if matches!(p[i + 5], b'K' | b'M' | 0x86 | 0x85 | b't' | b'J') => out.push((i + 1, 4)),
            _ => {}
        }
    }
    out
}

#[test]
fn checkpoint_truncations_and_flips() {
    let src = tiny_checkpoint();
    let bytes = std::fs::read(&src).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    // Each damaged-but-complete archive is read in full (the record CRCs catch the damage).
    for (label, b) in byte_mutants(&bytes, 24, 14, 1) {
        let f = write(tmp.path(), "model.pth", &b);
        p.run(&format!("model_final.pth {label}"), Some(&f), || uoais::checkpoint::load_state_dict(&f));
    }
    // The same bytes as a bare pickle and as safetensors (neither has a checksum).
    let records = zip_records(&src);
    let pkl = &records.iter().find(|(n, _)| n.ends_with("data.pkl")).unwrap().1;
    for (k, (label, b)) in byte_mutants(pkl, 40, 160, 2).into_iter().enumerate() {
        if k % 4 == 0 {
            let f = write(tmp.path(), "model.pkl", &b);
            p.run(&format!("data.pkl {label}"), Some(&f), || uoais::checkpoint::load_state_dict(&f));
        }
        p.run(&format!("unpickle {label}"), None, || uoais::checkpoint::pickle::unpickle(&b));
    }
    // A small state dict keeps the safetensors cases cheap.
    let state: uoais::checkpoint::StateDict = uoais::checkpoint::load_state_dict(&src).unwrap().into_iter().take(40).collect();
    let st = tmp.path().join("model.safetensors");
    uoais::checkpoint::save_safetensors(&st, &state, Default::default()).unwrap();
    let st_bytes = std::fs::read(&st).unwrap();
    // Damage concentrated in the JSON header, where the shapes and offsets are.
    let header_len = 8 + u64::from_le_bytes(st_bytes[..8].try_into().unwrap()) as usize;
    let mut head_mutants = byte_mutants(&st_bytes[..header_len], 30, 60, 3);
    head_mutants.iter_mut().for_each(|(_, h)| h.extend_from_slice(&st_bytes[header_len..]));
    for (label, b) in head_mutants {
        let f = write(tmp.path(), "model.safetensors", &b);
        p.run(&format!("safetensors {label}"), Some(&f), || uoais::checkpoint::load_state_dict(&f));
    }
    p.finish("checkpoint bytes");
}

/// Rewrites the integers of the tensor descriptions (size, stride, offset, numel) inside a
/// well-formed archive: the pickle stays valid, so materialisation sees lying shapes.
#[test]
fn checkpoint_lying_tensor_descriptions() {
    let src = tiny_checkpoint();
    let records = zip_records(&src);
    let pkl_index = records.iter().position(|(n, _)| n.ends_with("data.pkl")).unwrap();
    let pkl = records[pkl_index].1.clone();
    let ints = pickle_int_args(&pkl);
    assert!(ints.len() > 100, "found only {} integer arguments", ints.len());
    // Storages of the first tensors only: the integers changed belong to them, later tensors
    // then miss their storage (an error too), and the archive stays small.
    let top = uoais::checkpoint::pickle::unpickle(&pkl).unwrap();
    let Some(uoais::checkpoint::pickle::Value::Dict(items)) = top.get("model") else { panic!("no model dict") };
    let first: std::collections::HashSet<String> = items
        .iter()
        .take(40)
        .filter_map(|(_, v)| match v {
            uoais::checkpoint::pickle::Value::Tensor(t) => Some(format!("data/{}", t.storage.key)),
            _ => None,
        })
        .collect();
    let small: Vec<(String, Vec<u8>)> = records.iter().filter(|(n, _)| !n.contains("/data/") || first.iter().any(|k| n.ends_with(k.as_str()))).cloned().collect();
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = Rng(4);
    let mut p = Panics::default();
    let evil: [u32; 8] = [0, 1, 2, 255, 65535, 0x7fff_ffff, 0xffff_ffff, 0x8000_0000];
    for case in 0..80 {
        let mut b = pkl.clone();
        // Early tensors matter most: they are materialised before any missing storage stops us.
        let (at, width) = ints[rng.below(ints.len().min(400))];
        let v = evil[rng.below(evil.len())];
        b[at..at + width].copy_from_slice(&v.to_le_bytes()[..width]);
        let mut recs = small.clone();
        let i = recs.iter().position(|(n, _)| n.ends_with("data.pkl")).unwrap();
        recs[i].1 = b;
        let f = tmp.path().join("lying.pth");
        write_zip(&f, &recs);
        p.run(&format!("case {case}: integer at {at} set to {v}"), Some(&f), || uoais::checkpoint::load_state_dict(&f));
    }
    p.finish("checkpoint tensor descriptions");
}

// ---- configs ---------------------------------------------------------------------------------

#[test]
fn yaml_mangled() {
    let src = test_fixture_dir("tiny_rgbd").join("config.yaml");
    let text = std::fs::read_to_string(&src).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    for (label, b) in byte_mutants(text.as_bytes(), 30, 60, 5) {
        let f = write(tmp.path(), "config.yaml", &b);
        p.run(&format!("config.yaml {label}"), Some(&f), || uoais::config::yaml::load_yaml(&f));
    }
    // Line-level: a value replaced by something of the wrong type or range.
    let tokens = [
        "-1", "0", "1e999", ".nan", "-.inf", "99999999999999999999", "[]", "[[[", "(1,", "'(1, 2'", "\"((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((1))\"",
        "{a: 1}", "null", "True", "''", "[640, -480]", "[0, 0]", "[1e30, 1e30]", "[.nan, .nan, .nan, .nan, .nan, .nan]",
        "[[], []]", "[[0.0]]", "*anchor", "&a [1, *a]", "!!binary AAAA",
    ];
    let lines: Vec<&str> = text.lines().collect();
    let mut rng = Rng(6);
    for case in 0..150 {
        let mut l: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        let i = rng.below(l.len());
        let tok = rng.pick(&tokens);
        match l[i].split_once(':') {
            Some((k, _)) => l[i] = format!("{k}: {tok}"),
            None => l[i] = format!("{} {tok}", l[i]),
        }
        let f = write(tmp.path(), "config.yaml", l.join("\n").as_bytes());
        p.run(&format!("case {case}: line {} = {}", i + 1, l[i]), Some(&f), || uoais::config::yaml::load_yaml(&f));
    }
    let deep = format!("MODEL:\n  WEIGHTS: \"{}1{}\"\n", "(".repeat(200_000), ")".repeat(200_000));
    let f = write(tmp.path(), "deep.yaml", deep.as_bytes());
    p.run("a string of 200 000 nested parentheses", Some(&f), || uoais::config::yaml::load_yaml(&f));
    p.finish("yaml");
}

// ---- colour / depth inputs -------------------------------------------------------------------

#[test]
fn png_inputs_truncated_and_flipped() {
    let t = test_fixture_dir("tiny_rgbd");
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    for (name, seed) in [("rgb.png", 7u64), ("depth.png", 8)] {
        let bytes = std::fs::read(t.join(name)).unwrap();
        // The header chunks (IHDR: width, height, bit depth, colour type) get extra attention.
        let mut m = byte_mutants(&bytes, 15, 15, seed);
        m.extend(byte_mutants(&bytes[..64], 0, 30, seed + 100).into_iter().map(|(l, mut h)| {
            h.extend_from_slice(&bytes[64..]);
            (format!("header {l}"), h)
        }));
        for (label, b) in m {
            let f = write(tmp.path(), name, &b);
            p.run(&format!("{name} {label} read_rgb"), Some(&f), || uoais::preprocess::read_rgb(&f));
            p.run(&format!("{name} {label} read_depth"), Some(&f), || uoais::preprocess::read_depth(&f, uoais::preprocess::DepthScale::Auto));
            p.run(&format!("{name} {label} read_label_png"), Some(&f), || uoais::data::png::read_label_png(&f));
            p.run(&format!("{name} {label} read_mask_png"), Some(&f), || uoais::data::png::read_mask_png(&f));
        }
    }
    p.finish("png inputs");
}

/// A `.npy` file with the given header text and payload.
fn npy(header: &str, payload: &[u8]) -> Vec<u8> {
    let mut h = header.to_string();
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(h.len() as u16).to_le_bytes());
    out.extend_from_slice(h.as_bytes());
    out.extend_from_slice(payload);
    out
}

#[test]
fn npy_lying_headers() {
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    let payload: Vec<u8> = (0..64u16).flat_map(|v| (600 + v).to_le_bytes()).collect();
    let headers = [
        "{'descr': '<u2', 'fortran_order': False, 'shape': (8, 8), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (4294967296, 4294967296), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (4294967297, 4294967296), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (18446744073709551615, 2), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (3037000500, 3037000500, 1), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (99999999999999999999999, 1), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (-8, 8), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (0, 8), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (8, 8, 3), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (16, 16), }",
        "{'descr': '<f8', 'fortran_order': False, 'shape': (8, 8), }",
        "{'descr': '<u1', 'fortran_order': False, 'shape': (8, 8), }",
        "{'descr': '<u16', 'fortran_order': False, 'shape': (8, 8), }",
        "{'descr': '<c8', 'fortran_order': False, 'shape': (2, 2), }",
        "{'descr': '', 'fortran_order': False, 'shape': (8, 8), }",
        "{'descr': '<f4', 'fortran_order': True, 'shape': (4, 4), }",
        "{'descr': '<u2', 'shape': (8, 8), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (8, 8",
        "{'descr': '<u2', 'fortran_order': False, 'shape': ((((8, 8), }",
        "{'shape': (8, 8), 'descr': '<u2', 'fortran_order': False}",
        "",
    ];
    for (k, h) in headers.iter().enumerate() {
        let f = write(tmp.path(), "depth.npy", &npy(h, &payload));
        p.run(&format!("header {k}: {h}"), Some(&f), || uoais::preprocess::read_depth(&f, uoais::preprocess::DepthScale::Auto));
    }
    // A header length pointing past the end, and one-byte files.
    let mut long = npy(headers[0], &payload);
    long[8..10].copy_from_slice(&u16::MAX.to_le_bytes());
    let mut v2 = npy(headers[0], &payload);
    v2[6] = 2;
    for (label, b) in [("header length 65535", long), ("version 2 with a v1 header", v2), ("magic only", b"\x93NUMPY".to_vec())] {
        let f = write(tmp.path(), "depth.npy", &b);
        p.run(label, Some(&f), || uoais::preprocess::read_depth(&f, uoais::preprocess::DepthScale::Auto));
    }
    for (label, b) in byte_mutants(&npy(headers[0], &payload), 20, 80, 9) {
        let f = write(tmp.path(), "depth.npy", &b);
        p.run(&format!("npy {label}"), Some(&f), || uoais::preprocess::read_depth(&f, uoais::preprocess::DepthScale::Auto));
    }
    p.finish("npy");
}

// ---- evaluation inputs -----------------------------------------------------------------------

/// A valid saved-predictions file of a 24×32 image with two instances.
fn sample_predictions() -> Value {
    use uoais::structures::bin_mask::{BinMask, Rect};
    let (h, w) = (24, 32);
    let m = |y0, x0, y1, x1| uoais::output::predictions::encode_mask(&BinMask::from_fn(h, w, Rect { y0, x0, y1, x1 }, |_, _| true));
    let inst = |b: [f64; 4], s: f64, occ: bool, v, a| json!({"box": b, "score": s, "occluded": occ, "occlusion_score": 0.7, "visible_mask": v, "amodal_mask": a});
    json!({
        "image": "x.png", "height": h, "width": w,
        "instances": [
            inst([2.0, 3.0, 12.0, 14.0], 0.9, true, json!(m(3, 2, 10, 12)), json!(m(3, 2, 14, 12))),
            inst([10.0, 1.0, 30.0, 20.0], 0.8, false, json!(m(1, 10, 20, 30)), json!(m(1, 10, 20, 30))),
        ],
        "foreground": m(0, 0, 24, 32),
    })
}

#[test]
fn saved_predictions_mangled() {
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    let good = sample_predictions();
    let f = write(tmp.path(), "x.json", good.to_string().as_bytes());
    assert!(uoais::eval::image::ImagePred::from_predictions(&uoais::output::predictions::ImagePredictions::read(&f).unwrap(), None, "x").is_ok());
    let mut cases = json_mutants(&good, 300, 10);
    cases.extend(byte_mutants(good.to_string().as_bytes(), 20, 40, 11).into_iter().filter_map(|(l, b)| serde_json::from_slice(&b).ok().map(|v| (l, v))));
    // Sizes and RLEs that agree with each other but lie: zero-length runs (pycocotools' toBbox
    // wraps around on them), h·w overflowing to 0, an image too large to allocate.
    let counts = |c: Vec<u32>, h: usize, w: usize| uoais::structures::rle::Rle { height: h, width: w, counts: c }.to_counts_string();
    let sized = |h: u64, w: u64, c: String| {
        let mut v = good.clone();
        v["height"] = json!(h);
        v["width"] = json!(w);
        let m = json!({"size": [h, w], "counts": c});
        v["foreground"] = m.clone();
        for i in 0..2 {
            v["instances"][i]["visible_mask"] = m.clone();
            v["instances"][i]["amodal_mask"] = m.clone();
        }
        v
    };
    cases.push(("4x4 masks with zero-length runs [0, 0, 16]".into(), sized(4, 4, counts(vec![0, 0, 16], 4, 4))));
    cases.push(("4x4 masks with zero-length runs [0, 0, 3, 0, 13]".into(), sized(4, 4, counts(vec![0, 0, 3, 0, 13], 4, 4))));
    cases.push(("4x4 masks with zero-length runs [5, 0, 0, 0, 11]".into(), sized(4, 4, counts(vec![5, 0, 0, 0, 11], 4, 4))));
    cases.push(("2^32 x 2^32 image, empty counts".into(), sized(1 << 32, 1 << 32, String::new())));
    cases.push(("2^32 x 2^32 image, counts [0]".into(), sized(1 << 32, 1 << 32, counts(vec![0], 1, 1))));
    cases.push(("100000 x 100000 image, all background".into(), sized(100_000, 100_000, counts(vec![u32::MAX, u32::MAX, 1_410_065_410], 1, 1))));
    for (label, v) in cases {
        let f = write(tmp.path(), "x.json", v.to_string().as_bytes());
        let read = p.run(&format!("{label} (read)"), Some(&f), || uoais::output::predictions::ImagePredictions::read(&f));
        if let Some(pred) = read {
            // What the OSD / OCID metrics do with the file next.
            let what = pred.describe("x");
            let img = p.run(&format!("{label} (decode)"), Some(&f), || uoais::eval::image::ImagePred::from_predictions(&pred, Some(0.5), &what));
            if let Some(img) = img {
                p.run::<_, String>(&format!("{label} (paint)"), None, || Ok(uoais::eval::visible::paint_prediction(&img)));
            }
        }
    }
    p.finish("saved predictions");
}

#[test]
fn coco_files_mangled() {
    let c = test_fixture_dir("metrics").join("coco/c01");
    let (gt, dets) = (read_json(&c.join("gt.json")), read_json(&c.join("dets.json")));
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    use uoais::data::coco::{load_results, read_results};
    use uoais::eval::coco::{evaluate, CocoApi, CocoGt, IouType};
    let run_eval = |p: &mut Panics, label: &str, gt_v: &Value, dets_v: &Value| {
        let gf = write(tmp.path(), "gt.json", gt_v.to_string().as_bytes());
        let df = write(tmp.path(), "dets.json", dets_v.to_string().as_bytes());
        let g = p.run(&format!("{label} (gt)"), Some(&gf), || CocoGt::from_file(&gf, "segmentation", CocoApi::Uoais, &|_| true));
        let d = p.run(&format!("{label} (dets)"), Some(&df), || read_results(&df));
        if let (Some(g), Some(d)) = (g, d) {
            if let Some(dt) = p.run(&format!("{label} (loadRes)"), None, || load_results(&g, d, CocoApi::Uoais)) {
                for iou in [IouType::Segm, IouType::Bbox] {
                    p.run::<_, String>(&format!("{label} (evaluate {iou:?})"), None, || Ok(evaluate(&g, &dt, iou, CocoApi::Uoais)));
                }
            }
        }
    };
    for (label, v) in json_mutants(&gt, 90, 12) {
        run_eval(&mut p, &format!("gt {label}"), &v, &dets);
    }
    for (label, v) in json_mutants(&dets, 90, 13) {
        run_eval(&mut p, &format!("dets {label}"), &gt, &v);
    }
    p.finish("coco files");
}

#[test]
fn uoais_sim_annotations_mangled() {
    let root = test_fixture_dir("tiny_rgbd").join("tiny_dataset/UOAIS-Sim");
    let ann = read_json(&root.join("annotations/coco_anns_uoais_sim_train.json"));
    let images = root.join("train");
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    let mut cases = json_mutants(&ann, 100, 14);
    cases.extend(byte_mutants(ann.to_string().as_bytes(), 30, 30, 15).into_iter().map(|(l, b)| (l, serde_json::from_slice(&b).unwrap_or(Value::Null))));
    for (label, v) in cases {
        let f = write(tmp.path(), "coco_anns_uoais_sim_train.json", v.to_string().as_bytes());
        let ds = p.run(&format!("{label} (open)"), Some(&f), || uoais::data::uoais_sim::UoaisSimDataset::from_files(&f, &images));
        if let Some(ds) = ds {
            for i in 0..ds.len() {
                p.run(&format!("{label} (sample {i})"), None, || ds.get(i));
            }
        }
    }
    p.finish("uoais-sim annotations");
}

// ---- meshes ----------------------------------------------------------------------------------

const OBJ: &str = "# cube\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
f 1 2 3 4\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

fn ply_binary() -> Vec<u8> {
    let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
    for v in [[0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.5]] {
        v.iter().for_each(|c| b.extend_from_slice(&c.to_le_bytes()));
    }
    for f in [[0i32, 1, 2], [0, 2, 3]] {
        b.push(3);
        f.iter().for_each(|i| b.extend_from_slice(&i.to_le_bytes()));
    }
    b
}

#[test]
fn meshes_broken() {
    use uoais::synth::mesh_io::load_mesh;
    use uoais::synth::shapes::UserMesh;
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    let ply_ascii = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0.5\n3 0 1 2\n3 0 2 3\n";
    let mut cases: Vec<(String, &str, Vec<u8>)> = Vec::new();
    for (name, ext, bytes, seed) in [("obj", "obj", OBJ.as_bytes().to_vec(), 16u64), ("ply ascii", "ply", ply_ascii.as_bytes().to_vec(), 17), ("ply binary", "ply", ply_binary(), 18)] {
        for (l, b) in byte_mutants(&bytes, 30, 120, seed) {
            cases.push((format!("{name} {l}"), ext, b));
        }
    }
    let handmade: [(&str, &str, String); 12] = [
        ("obj index beyond the vertices", "obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n".into()),
        ("obj negative index before the first vertex", "obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n".into()),
        ("obj huge index", "obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999\n".into()),
        ("obj i64::MIN index", "obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -9223372036854775808\n".into()),
        ("obj NaN vertex", "obj", "v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".into()),
        ("obj huge coordinates", "obj", "v 0 0 -1e200\nv 1e200 0 0\nv 0 1e200 0\nf 1 2 3\n".into()),
        ("obj degenerate (all one point)", "obj", "v 1 1 1\nv 1 1 1\nv 1 1 1\nf 1 2 3\n".into()),
        ("obj no faces", "obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n".into()),
        ("ply huge vertex count", "ply", ply_ascii.replace("element vertex 4", "element vertex 18446744073709551615")),
        ("ply huge count of an element without properties", "ply", ply_ascii.replace("element face 2", "element junk 18446744073709551615\nelement face 2")),
        ("ply list length 1e9", "ply", ply_ascii.replace("3 0 2 3", "1000000000 0 2 3")),
        ("ply face index out of range", "ply", ply_ascii.replace("3 0 2 3", "3 0 2 9")),
    ];
    for (l, ext, s) in handmade {
        cases.push((l.to_string(), ext, s.into_bytes()));
    }
    for (label, ext, b) in cases {
        let f = write(tmp.path(), &format!("mesh.{ext}"), &b);
        let started = std::time::Instant::now();
        if let Some(m) = p.run(&label, Some(&f), || load_mesh(&f)) {
            if let Some(u) = p.run::<_, String>(&format!("{label} (normalise)"), None, || Ok(UserMesh::new("m".into(), &m))) {
                if let Some(u) = u {
                    if let Err(e) = u.mesh.validate() {
                        p.cases.push(format!("{label}: the normalised mesh is invalid: {e}"));
                    }
                    if u.mesh.normals.iter().any(|n| !(n.x.is_finite() && n.y.is_finite() && n.z.is_finite())) {
                        p.cases.push(format!("{label}: the normalised mesh has non-finite normals"));
                    }
                }
            }
        }
        if started.elapsed().as_secs_f64() > 1.0 {
            p.cases.push(format!("{label}: took {:.1} s", started.elapsed().as_secs_f64()));
        }
    }
    p.finish("meshes");
}

// ---- the model on odd inputs -----------------------------------------------------------------

fn tiny_config() -> uoais::config::UoaisConfig {
    uoais::config::yaml::load_yaml(&test_fixture_dir("tiny_rgbd").join("config.yaml")).unwrap()
}

fn tiny_state() -> uoais::checkpoint::StateDict {
    uoais::checkpoint::load_state_dict(&tiny_checkpoint()).unwrap()
}

fn predictor(cfg: &uoais::config::UoaisConfig, state: &uoais::checkpoint::StateDict) -> anyhow::Result<uoais::predictor::Predictor> {
    uoais::predictor::Predictor::from_state_dict(cfg, state, &tiny_checkpoint(), &candle_core::Device::Cpu)
}

fn tiny_frame() -> (uoais::preprocess::RgbImage, uoais::preprocess::DepthImage) {
    let t = test_fixture_dir("tiny_rgbd");
    (uoais::preprocess::read_rgb(&t.join("rgb.png")).unwrap(), uoais::preprocess::read_depth(&t.join("depth.png"), uoais::preprocess::DepthScale::Auto).unwrap())
}

#[test]
fn model_rejects_malformed_input_tensors() {
    use candle_core::{DType, Device, Tensor};
    let p = predictor(&tiny_config(), &tiny_state()).unwrap();
    let net = p.net();
    let mut panics = Panics::default();
    let dev = Device::Cpu;
    let z = |dims: &[usize]| Tensor::zeros(dims, DType::F32, &dev).unwrap();
    let mut nan = vec![0f32; 6 * 64 * 64];
    nan[1234] = f32::NAN;
    let nan = Tensor::from_vec(nan, (1, 6, 64, 64), &dev).unwrap();
    let cases: Vec<(&str, Tensor, (usize, usize), &str)> = vec![
        ("5 channels", z(&[1, 5, 64, 64]), (64, 64), "channels"),
        ("3 channels for the RGB-D model", z(&[1, 3, 64, 64]), (64, 64), "channels"),
        ("batch of 2", z(&[2, 6, 64, 64]), (64, 64), "one image at a time"),
        ("3-d input", z(&[6, 64, 64]), (64, 64), "one image at a time"),
        ("0x0 input", z(&[1, 6, 0, 0]), (0, 0), "non-empty"),
        ("not padded to 32", z(&[1, 6, 50, 70]), (50, 70), "multiple of 32"),
        ("image larger than the padded input", z(&[1, 6, 32, 32]), (40, 40), "inside the padding"),
        ("a NaN pixel", nan, (64, 64), "NaN"),
    ];
    for (label, x, size, want) in cases {
        let r = panics.run(label, None, || match net.forward(&x, size, &mut uoais::util::trace::Trace::off()) {
            Ok(_) => Err(format!("accepted {:?}", x.dims())),
            Err(e) if format!("{e:#}").contains(want) => Ok(()),
            Err(e) => Err(format!("error does not say {want:?}: {e:#}")),
        });
        if r.is_none() {
            panics.cases.push(format!("{label}: not refused with a clear error"));
        }
    }
    // A zero input the size of one res5 cell runs (nothing to detect, but no failure).
    let r = panics.run("32x32 zeros", None, || net.forward(&z(&[1, 6, 32, 32]), (8, 8), &mut uoais::util::trace::Trace::off()));
    if let Some(out) = r {
        println!("32x32 zero input: {} proposals, {} detections", out.num_proposals, out.detections.len());
    }
    panics.finish("malformed input tensors");
}

#[test]
fn predictor_on_tiny_and_odd_image_sizes() {
    let state = tiny_state();
    let (rgb, depth) = tiny_frame();
    let mut panics = Panics::default();
    for (w, h) in [(8, 8), (1, 1), (31, 17)] {
        let mut cfg = tiny_config();
        (cfg.input.img_size, cfg.rpn.post_nms_topk_test, cfg.roi_heads.detections_per_image) = ((w, h), 100, 8);
        let label = format!("IMG_SIZE {w}x{h}");
        let Some(p) = panics.run(&label, None, || predictor(&cfg, &state)) else { continue };
        let started = std::time::Instant::now();
        if let Some(pred) = panics.run(&label, None, || p.predict(Some(&rgb), Some(&depth))) {
            let inst = &pred.instances;
            println!("{label}: {} instances from {} proposals in {:.2} s", inst.len(), pred.num_proposals, started.elapsed().as_secs_f64());
            let ok_box = |b: &[f32; 4]| b.iter().all(|v| v.is_finite()) && b[0] >= 0.0 && b[1] >= 0.0 && b[2] <= w as f32 && b[3] <= h as f32;
            if inst.image_size != (h, w) || !inst.boxes.iter().all(ok_box) || !inst.scores.iter().all(|s| (0.0..=1.0).contains(s)) {
                panics.cases.push(format!("{label}: results outside the image or not finite: {:?} {:?}", inst.boxes, inst.scores));
            }
            if inst.amodal_masks.iter().chain(&inst.visible_masks).any(|m| m.size() != (h, w)) {
                panics.cases.push(format!("{label}: a mask is not {h}x{w}"));
            }
        }
    }
    // Results mapped to another size: odd ones work, empty and absurd ones are refused.
    let mut cfg = tiny_config();
    cfg.input.img_size = (32, 24);
    let p = predictor(&cfg, &state).unwrap();
    let at = |hw| p.predict_at(Some(&rgb), Some(&depth), Some(hw), &mut uoais::util::trace::Trace::off(), &mut uoais::util::timing::StageTimer::disabled());
    match panics.run("output size 3x1000", None, || at((3, 1000))) {
        Some(pred) if pred.instances.amodal_masks.iter().all(|m| m.size() == (3, 1000)) => {}
        Some(_) => panics.cases.push("output size 3x1000: masks of another size".into()),
        None => panics.cases.push("output size 3x1000 refused".into()),
    }
    for hw in [(0, 5), (1 << 20, 1 << 20), (usize::MAX, 2)] {
        if panics.run(&format!("output size {hw:?}"), None, || at(hw)).is_some() {
            panics.cases.push(format!("output size {hw:?} was accepted"));
        }
    }
    cfg.input.img_size = (0, 0);
    if panics.run("IMG_SIZE 0x0", None, || predictor(&cfg, &state)).is_some() {
        panics.cases.push("IMG_SIZE 0x0 was accepted".into());
    }
    cfg.input.img_size = (1 << 40, 480);
    if panics.run("IMG_SIZE 2^40 x 480", None, || predictor(&cfg, &state)).is_some() {
        panics.cases.push("IMG_SIZE 2^40 x 480 was accepted".into());
    }
    panics.finish("odd image sizes");
}

#[test]
fn no_nan_reaches_the_network() {
    use uoais::preprocess::{prepare_with, read_depth_with, DepthOptions, DepthScale, InputSpec};
    let cfg = tiny_config();
    let spec = InputSpec::from_config(&cfg).unwrap();
    let (rgb, _) = tiny_frame();
    let (w, h) = (rgb.width, rgb.height);
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = Rng(19);
    // Depth with NaN, ±inf, negative, zero and huge values, read with NaN-as-invalid.
    let specials = [f32::NAN, f32::INFINITY, -f32::INFINITY, -5.0, 0.0, 1e30, f32::MAX, 1e-30];
    let values: Vec<f32> = (0..w * h).map(|_| if rng.below(3) == 0 { *rng.pick(&specials) } else { 250.0 + rng.below(2000) as f32 }).collect();
    let f = write(tmp.path(), "depth.npy", &uoais::preprocess::npy::write_npy_f32(&[h, w], &values));
    let e = uoais::preprocess::read_depth(&f, DepthScale::Auto).unwrap_err().to_string();
    assert!(e.contains("NaN") && e.contains("depth.npy"), "{e}");
    for scale in [DepthScale::Auto, DepthScale::Factor(1000.0), DepthScale::Factor(1e-30)] {
        let depth = match read_depth_with(&f, &DepthOptions { scale, non_finite_as_invalid: true, ..Default::default() }) {
            Ok(d) => d,
            Err(e) => {
                println!("{scale:?}: refused: {e}");
                continue;
            }
        };
        let x = prepare_with(Some(&rgb), Some(&depth), &spec).unwrap().to_tensor_with(&spec, &candle_core::Device::Cpu).unwrap();
        assert_eq!(uoais::checkpoint::count_non_finite(&x).unwrap(), 0, "{scale:?}: the network input holds non-finite values");
    }
    // Normalisation constants that would make the input non-finite are refused.
    for (mean, std) in [(f32::NAN, 1.0), (0.0, 1e-45), (f32::INFINITY, 1.0), (0.0, f32::NAN)] {
        let mut bad = cfg.clone();
        bad.input.pixel_mean[2] = mean;
        bad.input.pixel_std[2] = std;
        let e = InputSpec::from_config(&bad).map(|_| ()).unwrap_err().to_string();
        assert!(e.contains("PIXEL"), "mean {mean} std {std}: {e}");
    }
    // NaN weights are refused when the model is built, naming the tensor.
    let mut state = tiny_state();
    let name = "roi_heads.box_predictor.cls_score.weight";
    let t = &state[name];
    let mut v = t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    v[3] = f32::NAN;
    let nan = candle_core::Tensor::from_vec(v, t.dims(), &candle_core::Device::Cpu).unwrap();
    state.insert(name.to_string(), nan);
    let e = format!("{:#}", predictor(&cfg, &state).map(|_| ()).unwrap_err());
    assert!(e.contains(name) && e.contains("NaN") && e.contains("model_final.pth"), "{e}");
}

#[test]
fn config_that_does_not_fit_the_checkpoint() {
    let state = tiny_state();
    // The full-width RGB-D preset against the narrow tiny checkpoint: every conv is mis-shaped.
    let e = format!("{:#}", predictor(&uoais::config::presets::rgbd(), &state).map(|_| ()).unwrap_err());
    println!("{}", e.lines().take(6).collect::<Vec<_>>().join("\n"));
    assert!(e.contains("model_final.pth does not fit the model"), "{e}");
    assert!(e.contains("wrong shape") && e.contains("backbone.bottom_up_rgb.stem.conv1.weight: model [64, 3, 7, 7], checkpoint [16, 3, 7, 7]"), "{e}");
    // One width changed in the YAML.
    let mut cfg = tiny_config();
    cfg.backbone.resnet.res2_out_channels = 64;
    let e = format!("{:#}", predictor(&cfg, &state).map(|_| ()).unwrap_err());
    assert!(e.contains("backbone.bottom_up_rgb.res2.0.conv3.weight: model [64, 8, 1, 1], checkpoint [32, 8, 1, 1]"), "{e}");
    // The depth-only config against the RGB-D checkpoint: names missing and unexpected.
    let e = format!("{:#}", predictor(&uoais::config::presets::tiny_depth(), &state).map(|_| ()).unwrap_err());
    assert!(e.contains("missing") && e.contains("backbone.bottom_up.stem.conv1.weight") && e.contains("unexpected"), "{e}");
}

/// Config values of the right type but an absurd value: building the model and running it must
/// fail with an error (or work), never panic. Random weights, a 64×48 input for speed.
#[test]
fn absurd_config_values() {
    use uoais::checkpoint::{record_shapes, Fill};
    use uoais::config::UoaisConfig;
    use uoais::modeling::uoais_net::UoaisNet;
    type Tweak = fn(&mut UoaisConfig);
    // (what, must it be refused, the change)
    let tweaks: Vec<(&str, bool, Tweak)> = vec![
        ("no tweak", false, |_| {}),
        ("ANCHOR_GENERATOR.SIZES []", true, |c| c.anchors.sizes.clear()),
        ("ANCHOR_GENERATOR.SIZES [[]]*5", true, |c| c.anchors.sizes.iter_mut().for_each(Vec::clear)),
        ("ANCHOR_GENERATOR.SIZES [[0]]*5", true, |c| c.anchors.sizes.iter_mut().for_each(|s| *s = vec![0.0])),
        ("ANCHOR_GENERATOR.SIZES [[-32]]*5", true, |c| c.anchors.sizes.iter_mut().for_each(|s| *s = vec![-32.0])),
        ("ASPECT_RATIOS [[]]", true, |c| c.anchors.aspect_ratios = vec![vec![]]),
        ("ASPECT_RATIOS [[0]]", true, |c| c.anchors.aspect_ratios = vec![vec![0.0]]),
        ("ASPECT_RATIOS [[NaN]]", true, |c| c.anchors.aspect_ratios = vec![vec![f32::NAN]]),
        ("ANCHOR offset NaN", true, |c| c.anchors.offset = f32::NAN),
        ("RPN.IN_FEATURES []", true, |c| c.rpn.in_features.clear()),
        ("RPN.IN_FEATURES [p9]", true, |c| c.rpn.in_features = vec!["p9".into()]),
        ("ROI_HEADS.IN_FEATURES [p2]", true, |c| c.roi_heads.in_features = vec!["p2".into()]),
        ("ROI_HEADS.IN_FEATURES []", true, |c| c.roi_heads.in_features.clear()),
        ("RESNETS.OUT_FEATURES [res2]", true, |c| c.backbone.resnet.out_features = vec!["res2".into()]),
        ("RESNETS.OUT_FEATURES []", true, |c| c.backbone.resnet.out_features.clear()),
        ("RESNETS.DEPTH 18", true, |c| c.backbone.resnet.depth = 18),
        ("RESNETS.WIDTH_PER_GROUP 0", true, |c| c.backbone.resnet.width_per_group = 0),
        ("RESNETS.STEM_OUT_CHANNELS 0", true, |c| c.backbone.resnet.stem_out_channels = 0),
        ("FPN.OUT_CHANNELS 0", true, |c| (c.backbone.fpn_out_channels, c.box_head.conv_dim, c.mask_head.conv_dim) = (0, 0, 0)),
        ("BACKBONE.FREEZE_AT 9", true, |c| c.backbone.resnet.freeze_at = 9),
        ("PRE_NMS_TOPK_TEST 0", false, |c| c.rpn.pre_nms_topk_test = 0),
        ("POST_NMS_TOPK_TEST 0", false, |c| c.rpn.post_nms_topk_test = 0),
        ("RPN.NMS_THRESH NaN", true, |c| c.rpn.nms_thresh = f32::NAN),
        ("RPN.NMS_THRESH -1", true, |c| c.rpn.nms_thresh = -1.0),
        ("PROPOSAL_GENERATOR.MIN_SIZE NaN", true, |c| c.rpn.min_size = f32::NAN),
        ("RPN.BBOX_REG_WEIGHTS 0", true, |c| c.rpn.bbox_reg_weights = [0.0; 4]),
        ("ROI_HEADS.NUM_CLASSES 0", true, |c| c.roi_heads.num_classes = 0),
        ("ROI_HEADS.NUM_CLASSES 3", false, |c| c.roi_heads.num_classes = 3),
        ("SCORE_THRESH_TEST NaN", true, |c| c.roi_heads.score_thresh_test = f32::NAN),
        ("SCORE_THRESH_TEST 2", true, |c| c.roi_heads.score_thresh_test = 2.0),
        ("NMS_THRESH_TEST NaN", true, |c| c.roi_heads.nms_thresh_test = f32::NAN),
        ("DETECTIONS_PER_IMAGE 0", false, |c| c.roi_heads.detections_per_image = 0),
        ("ROI_BOX_HEAD.POOLER_RESOLUTION 0", true, |c| c.box_head.pooler_resolution = 0),
        ("ROI_BOX_HEAD.POOLER_RESOLUTION 1", false, |c| c.box_head.pooler_resolution = 1),
        ("ROI_BOX_HEAD.NUM_CONV 0", false, |c| c.box_head.num_conv = 0),
        ("ROI_BOX_HEAD.NUM_FC 2", false, |c| c.box_head.num_fc = 2),
        ("ROI_BOX_HEAD.POOLER_TYPE ROIPool", true, |c| c.box_head.pooler_type = "ROIPool".into()),
        ("ROI_BOX_HEAD.BBOX_REG_WEIGHTS 0", true, |c| c.box_head.bbox_reg_weights = [0.0; 4]),
        ("ROI_MASK_HEAD.POOLER_RESOLUTION 0", true, |c| c.mask_head.pooler_resolution = 0),
        ("ROI_MASK_HEAD.POOLER_RESOLUTION 1", false, |c| c.mask_head.pooler_resolution = 1),
        ("ROI_MASK_HEAD.POOLER_RESOLUTION 3", false, |c| c.mask_head.pooler_resolution = 3),
        ("ROI_MASK_HEAD.NUM_CONV 0", false, |c| c.mask_head.num_conv = 0),
        ("PREDICTION_ORDER []", false, |c| c.hom.prediction_order.clear()),
        ("PREDICTION_ORDER [V, V, V]", false, |c| c.hom.prediction_order = vec![uoais::config::HeadKind::Visible; 3]),
        ("GUIDANCE_TYPE add", false, |c| c.hom.guidance_type = "add".into()),
        ("GUIDANCE_TYPE xyz", true, |c| c.hom.guidance_type = "xyz".into()),
        ("no MLC, no HOM", false, |c| (c.hom.multi_level_coding, c.hom.hierarchical) = (false, false)),
        ("no occlusion head", false, |c| (c.hom.occ_cls_at_box, c.hom.occ_cls_at_mask) = (false, false)),
    ];
    let (rgb, depth) = tiny_frame();
    let mut p = Panics::default();
    for (label, must_refuse, tweak) in tweaks {
        let mut cfg = tiny_config();
        // Few proposals and detections keep random weights fast.
        (cfg.input.img_size, cfg.rpn.post_nms_topk_test, cfg.roi_heads.detections_per_image) = ((64, 48), 64, 5);
        tweak(&mut cfg);
        let started = std::time::Instant::now();
        let out = p.run(label, None, || -> anyhow::Result<_> {
            let (net, _) = record_shapes(&candle_core::Device::Cpu, Fill::Random { seed: 7 }, |vb| UoaisNet::load(&cfg, vb))?;
            uoais::predictor::Predictor::from_net(net, &candle_core::Device::Cpu)?.predict(Some(&rgb), Some(&depth))
        });
        println!("{label}: {} in {:.2} s", out.as_ref().map(|o| format!("{} instances", o.instances.len())).unwrap_or("error".into()), started.elapsed().as_secs_f64());
        if must_refuse && out.is_some() {
            p.cases.push(format!("{label}: accepted, but the model cannot mean it"));
        }
        if let Some(out) = out {
            let i = &out.instances;
            if !i.boxes.iter().flatten().chain(&i.scores).all(|v| v.is_finite()) {
                p.cases.push(format!("{label}: non-finite results {:?} {:?}", i.boxes, i.scores));
            }
        }
    }
    p.finish("absurd config values");
}

/// A torch zip pickle `{"model": {"w": tensor}}` whose one tensor views storage `0`
/// (FloatStorage of `numel` elements) with the given offset, size and stride.
fn tensor_pickle(offset: i64, size: &[i64], stride: &[i64], numel: i64) -> Vec<u8> {
    let s = |t: &str| {
        let mut b = vec![b'X'];
        b.extend_from_slice(&(t.len() as u32).to_le_bytes());
        b.extend_from_slice(t.as_bytes());
        b
    };
    // LONG1 with 8 bytes: any i64.
    let int = |v: i64| {
        let mut b = vec![0x8a, 8];
        b.extend_from_slice(&v.to_le_bytes());
        b
    };
    let tuple = |vals: &[i64]| {
        let mut b = vec![b'('];
        vals.iter().for_each(|&v| b.extend(int(v)));
        b.push(b't');
        b
    };
    let mut p = vec![0x80, 2, b'}'];
    p.extend(s("model"));
    p.push(b'}');
    p.extend(s("w"));
    p.extend_from_slice(b"ctorch._utils\n_rebuild_tensor_v2\n(");
    p.push(b'(');
    p.extend(s("storage"));
    p.extend_from_slice(b"ctorch\nFloatStorage\n");
    p.extend(s("0"));
    p.extend(s("cpu"));
    p.extend(int(numel));
    p.extend_from_slice(b"tQ");
    p.extend(int(offset));
    p.extend(tuple(size));
    p.extend(tuple(stride));
    p.push(0x89);
    p.extend_from_slice(b"ccollections\nOrderedDict\n)RtRss.");
    p
}

#[test]
fn checkpoint_crafted_views() {
    let tmp = tempfile::tempdir().unwrap();
    let f = tmp.path().join("crafted.pth");
    let storage: Vec<u8> = (0..6).flat_map(|v| (v as f32).to_le_bytes()).collect();
    let mut p = Panics::default();
    let zip = |pkl: Vec<u8>| write_zip(&f, &[("archive/data.pkl".into(), pkl), ("archive/data/0".into(), storage.clone())]);
    zip(tensor_pickle(0, &[2, 3], &[3, 1], 6));
    let ok = uoais::checkpoint::load_state_dict(&f).unwrap();
    assert_eq!(ok["w"].to_vec2::<f32>().unwrap(), vec![vec![0.0, 1.0, 2.0], vec![3.0, 4.0, 5.0]]);
    zip(tensor_pickle(0, &[3, 2], &[1, 3], 6));
    assert_eq!(uoais::checkpoint::load_state_dict(&f).unwrap()["w"].to_vec2::<f32>().unwrap(), vec![vec![0.0, 3.0], vec![1.0, 4.0], vec![2.0, 5.0]]);
    let cases: [(&str, i64, &[i64], &[i64]); 10] = [
        ("an empty view far past the storage", 1 << 40, &[0], &[1]),
        ("an empty 2-d view far past the storage", i64::MAX, &[3, 0], &[1, 1]),
        ("2^31 x 2^31 elements broadcast from one (stride 0)", 0, &[1 << 31, 1 << 31], &[0, 0]),
        ("2^62 elements broadcast from one (stride 0)", 0, &[1 << 62], &[0]),
        ("2^40 elements (4 TB) broadcast from one (stride 0)", 0, &[1 << 20, 1 << 20], &[0, 0]),
        ("size and stride of different length", 0, &[2, 3], &[3]),
        ("a view past the end", 1, &[2, 3], &[3, 1]),
        ("a stride that overflows", 0, &[2, 2], &[i64::MAX, i64::MAX]),
        ("a negative offset", -1, &[1], &[1]),
        ("a negative size", 0, &[-1], &[1]),
    ];
    for (label, offset, size, stride) in cases {
        zip(tensor_pickle(offset, size, stride, 6));
        p.run(label, Some(&f), || uoais::checkpoint::load_state_dict(&f));
    }
    p.finish("crafted tensor views");
}

#[test]
fn synth_settings_refused() {
    use uoais::synth::{write_dataset, DatasetOptions, Layout, SynthConfig};
    let tmp = tempfile::tempdir().unwrap();
    type Tweak = fn(&mut SynthConfig);
    let tweaks: [(&str, Tweak); 6] = [
        ("mesh fraction NaN", |c| c.mesh_fraction = f64::NAN),
        ("mesh fraction 2", |c| c.mesh_fraction = 2.0),
        ("focal 0", |c| c.focal = Some(0.0)),
        ("focal NaN", |c| c.focal = Some(f64::NAN)),
        ("2x2 image", |c| (c.width, c.height) = (2, 2)),
        ("5..=3 objects", |c| (c.min_objects, c.max_objects) = (5, 3)),
    ];
    let mut p = Panics::default();
    for (label, tweak) in tweaks {
        let mut config = SynthConfig::default();
        tweak(&mut config);
        let o = DatasetOptions { out: tmp.path().join("out"), num: 1, seed: 1, split: "train".into(), layout: Layout::UoaisSim, config, threads: Some(1), preview: 0, progress: false };
        if p.run(label, None, || write_dataset(&o)).is_some() {
            p.cases.push(format!("{label}: accepted"));
        }
    }
    p.finish("synth settings");
}
