//! The robustness tests' harness: pseudo-random byte and JSON mutants with fixed seeds, and a
//! collector that runs each case, records panics and checks that errors name the file.

use serde_json::{json, Value};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use uoais_dev::fixture::test_fixture_dir;


/// SplitMix64: tiny, deterministic, good enough to pick cut points and bytes.
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e3779b97f4a7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
        z ^ (z >> 31)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// Cases that panicked, with the panic message.
#[derive(Default)]
pub struct Panics {
    pub cases: Vec<String>,
    pub ran: usize,
    pub errors: usize,
}

impl Panics {
    /// Runs `f`; a panic is recorded under `label`, an `Err` must name `file` (when given).
    pub fn run<T, E: std::fmt::Debug>(&mut self, label: &str, file: Option<&Path>, f: impl FnOnce() -> Result<T, E>) -> Option<T> {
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

    pub fn finish(self, what: &str) {
        println!("{what}: {} cases, {} errors, {} problems", self.ran, self.errors, self.cases.len());
        assert!(self.cases.is_empty(), "{what}: {} of {} cases failed:\n{}", self.cases.len(), self.ran, self.cases.join("\n"));
    }
}

/// Byte-level mutants: truncations at `cuts` evenly spread points plus `flips` random damages
/// (1–4 flipped bytes, a run of 0xff, a deleted or duplicated span).
pub fn byte_mutants(bytes: &[u8], cuts: usize, flips: usize, seed: u64) -> Vec<(String, Vec<u8>)> {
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
pub fn nasty_values() -> Vec<Value> {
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
pub fn paths(v: &Value, prefix: &mut Vec<PathStep>, out: &mut Vec<Vec<PathStep>>) {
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
pub enum PathStep {
    Key(String),
    Index(usize),
}

/// The node at `path`, if an earlier replacement left it in place.
pub fn at_mut<'a>(v: &'a mut Value, path: &[PathStep]) -> Option<&'a mut Value> {
    path.iter().try_fold(v, |v, s| match s {
        PathStep::Key(k) => v.get_mut(k.as_str()),
        PathStep::Index(i) => v.get_mut(*i),
    })
}

/// Structured mutants: `n` copies, each with 1–3 random nodes replaced by a nasty value or
/// removed from their object.
pub fn json_mutants(v: &Value, n: usize, seed: u64) -> Vec<(String, Value)> {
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

pub fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

pub fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// The tiny RGB-D fixture's checkpoint, the seed of the checkpoint mutants.
pub fn tiny_checkpoint() -> PathBuf {
    test_fixture_dir("tiny_rgbd").join("model_final.pth")
}
