//! JSON helpers shared by the reports: NaN is written as the string `"NaN"` (as in the golden
//! fixtures) because JSON has no NaN, and the metric dicts keep the official key names.

use super::prf::PrfMetrics;
use serde_json::{json, Map, Value};

/// A float as JSON; NaN / ±inf become the strings "NaN" / "Infinity" / "-Infinity".
pub fn num(v: f64) -> Value {
    if v.is_nan() {
        Value::String("NaN".into())
    } else if v.is_infinite() {
        Value::String(if v > 0.0 { "Infinity" } else { "-Infinity" }.into())
    } else {
        json!(v)
    }
}

/// Reads a number written by [`num`] (also accepts integers).
pub fn as_f64(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) if s == "NaN" => Some(f64::NAN),
        Value::String(s) if s == "Infinity" => Some(f64::INFINITY),
        Value::String(s) if s == "-Infinity" => Some(f64::NEG_INFINITY),
        _ => None,
    }
}

/// The official metrics dict of one image (counts as integers).
pub fn prf_json(m: &PrfMetrics) -> Value {
    let mut o = Map::new();
    for (k, v) in PrfMetrics::KEYS.iter().zip(m.values()) {
        let is_count = matches!(*k, "obj_detected" | "obj_detected_075" | "obj_gt");
        o.insert(k.to_string(), if is_count { json!(v as u64) } else { num(v) });
    }
    Value::Object(o)
}

/// A dict of averaged values (every value a float).
pub fn float_dict(keys: &[&str], values: &[f64]) -> Value {
    Value::Object(keys.iter().zip(values).map(|(k, &v)| (k.to_string(), num(v))).collect())
}

pub fn pairs(a: &[(u32, u32)]) -> Value {
    Value::Array(a.iter().map(|&(g, p)| json!([g, p])).collect())
}

/// Serialises `v` (whose floats are never NaN) with `serde_json`.
pub fn plain<T: serde::Serialize>(v: &T) -> Value {
    serde_json::to_value(v).unwrap_or(Value::Null)
}
