//! Comparing a computed JSON report with an expected one (the golden `expected.json` files):
//! numbers to a relative tolerance, NaN only against NaN, everything else exactly. Used by the
//! tests and by `uoais eval-cases`, which checks every case that has an `expected.json`.

use uoais::eval::json::as_f64;
use serde_json::Value;

/// Keys of `expected.json` that are descriptions or NumPy artefacts, not results.
pub const NOT_RESULTS: [&str; 5] = ["description", "tags", "runtime_warnings", "official_multi_image_run_equals_aggregation", "summarize_text"];

#[derive(Debug, Default)]
pub struct JsonDiff {
    /// Human-readable mismatches (`path: expected … got …`).
    pub mismatches: Vec<String>,
    /// Number of numbers compared.
    pub numbers: usize,
    /// Largest relative difference seen among finite numbers.
    pub max_rel: f64,
}

impl JsonDiff {
    pub fn ok(&self) -> bool {
        self.mismatches.is_empty()
    }
}

/// Compares every key of `expected` (recursively) with `ours`; extra keys of `ours` are allowed.
pub fn compare_json(expected: &Value, ours: &Value, rel_tol: f64) -> JsonDiff {
    let mut d = JsonDiff::default();
    walk(expected, ours, "", rel_tol, &mut d);
    d
}

fn walk(e: &Value, o: &Value, path: &str, tol: f64, d: &mut JsonDiff) {
    if let (Some(a), Some(b)) = (number(e), number(o)) {
        d.numbers += 1;
        if a.is_nan() || b.is_nan() {
            if !(a.is_nan() && b.is_nan()) {
                d.mismatches.push(format!("{path}: expected {a} got {b}"));
            }
            return;
        }
        if a == b {
            return;
        }
        let rel = (a - b).abs() / a.abs().max(b.abs());
        d.max_rel = d.max_rel.max(rel);
        if !(rel <= tol) {
            d.mismatches.push(format!("{path}: expected {a:?} got {b:?} (rel {rel:.3e})"));
        }
        return;
    }
    match (e, o) {
        (Value::Object(em), Value::Object(om)) => {
            for (k, ev) in em {
                if NOT_RESULTS.contains(&k.as_str()) {
                    continue;
                }
                let p = format!("{path}.{k}");
                match om.get(k) {
                    Some(ov) => walk(ev, ov, &p, tol, d),
                    None => d.mismatches.push(format!("{p}: missing")),
                }
            }
        }
        (Value::Array(ea), Value::Array(oa)) => {
            if ea.len() != oa.len() {
                d.mismatches.push(format!("{path}: expected {} elements got {}", ea.len(), oa.len()));
                return;
            }
            for (i, (ev, ov)) in ea.iter().zip(oa).enumerate() {
                walk(ev, ov, &format!("{path}[{i}]"), tol, d);
            }
        }
        _ => {
            if e != o {
                d.mismatches.push(format!("{path}: expected {e} got {o}"));
            }
        }
    }
}

fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Number(_) => as_f64(v),
        Value::String(s) if s == "NaN" => Some(f64::NAN),
        _ => None,
    }
}
