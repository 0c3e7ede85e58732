//! docs/schema/predictions.schema.json: a valid draft 2020-12 schema that accepts every field
//! the writer can emit (each documented there and in the README) and refuses malformed files.
//! The tests that write predictions (infer_cli, cli_usability, eval_model, eval_predictions,
//! eval_errors, output) validate their files against it through `tests/common/schema.rs`.

mod common;
use common::schema as schema_common;

use serde_json::{json, Value};
use uoais::output::predictions::{encode_mask, ImagePredictions, InstancePrediction};
use uoais::structures::bin_mask::{BinMask, Rect};

/// A predictions file with every optional field present.
fn full() -> Value {
    let (h, w) = (24, 32);
    let m = |y0, x0, y1, x1| encode_mask(&BinMask::from_fn(h, w, Rect { y0, x0, y1, x1 }, |_, _| true));
    let inst = InstancePrediction {
        bbox: [2.0, 3.0, 12.0, 14.0],
        score: 0.9,
        occluded: true,
        occlusion_score: Some(0.7),
        visible_mask: m(3, 2, 10, 12),
        amodal_mask: m(3, 2, 14, 12),
        invisible_mask: Some(m(10, 2, 14, 12)),
    };
    let p = ImagePredictions { image: "x.png".into(), height: h, width: w, instances: vec![inst], foreground: Some(m(0, 0, 24, 32)), source: None };
    serde_json::to_value(&p).unwrap()
}

#[test]
fn every_field_the_writer_emits_is_in_the_schema() {
    let v = full();
    assert!(schema_common::violations(&v).is_empty(), "{:?}", schema_common::violations(&v));
    // Optional fields left out: still valid.
    let mut minimal = v.clone();
    minimal.as_object_mut().unwrap().remove("foreground");
    for k in ["occlusion_score", "invisible_mask"] {
        minimal["instances"][0].as_object_mut().unwrap().remove(k);
    }
    assert!(schema_common::violations(&minimal).is_empty());
    let mut none = v.clone();
    none["instances"] = json!([]);
    assert!(schema_common::violations(&none).is_empty(), "an image without detections");
}

#[test]
fn malformed_files_are_refused_by_the_schema() {
    let set = |path: &[&str], value: Value| {
        let mut v = full();
        let mut at = &mut v;
        for p in &path[..path.len() - 1] {
            at = if let Ok(i) = p.parse::<usize>() { &mut at[i] } else { &mut at[*p] };
        }
        at[path[path.len() - 1]] = value;
        v
    };
    let remove = |path: &[&str]| {
        let mut v = full();
        let mut at = &mut v;
        for p in &path[..path.len() - 1] {
            at = if let Ok(i) = p.parse::<usize>() { &mut at[i] } else { &mut at[*p] };
        }
        at.as_object_mut().unwrap().remove(path[path.len() - 1]);
        v
    };
    let cases = [
        ("no box", remove(&["instances", "0", "box"])),
        ("no height", remove(&["height"])),
        ("box of 3 numbers", set(&["instances", "0", "box"], json!([1.0, 2.0, 3.0]))),
        ("box as a string", set(&["instances", "0", "box"], json!("1 2 3 4"))),
        ("negative box coordinate", set(&["instances", "0", "box"], json!([-1.0, 2.0, 3.0, 4.0]))),
        ("score above 1", set(&["instances", "0", "score"], json!(1.5))),
        ("occluded as a number", set(&["instances", "0", "occluded"], json!(1))),
        ("unknown instance field", set(&["instances", "0", "bbox"], json!([1.0, 2.0, 3.0, 4.0]))),
        ("unknown top-level field", set(&["extra"], json!(1))),
        ("width zero", set(&["width"], json!(0))),
        ("mask size of 3", set(&["instances", "0", "visible_mask", "size"], json!([24, 32, 1]))),
        ("mask counts as a list", set(&["instances", "0", "amodal_mask", "counts"], json!([1, 2]))),
        ("mask counts with a bad character", set(&["instances", "0", "amodal_mask", "counts"], json!("ab~"))),
    ];
    for (label, v) in cases {
        assert!(!schema_common::violations(&v).is_empty(), "{label}: accepted");
    }
}

/// The README documents every field of the schema.
#[test]
fn the_readme_documents_every_field() {
    let readme = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let schema: Value = serde_json::from_str(&std::fs::read_to_string(schema_common::schema_path()).unwrap()).unwrap();
    let mut fields: Vec<String> = Vec::new();
    for props in [&schema["properties"], &schema["$defs"]["instance"]["properties"], &schema["$defs"]["rle"]["properties"]] {
        fields.extend(props.as_object().unwrap().keys().cloned());
        for (k, p) in props.as_object().unwrap() {
            if !p.get("$ref").is_some() {
                assert!(p.get("description").is_some(), "schema field {k} has no description");
            }
        }
    }
    for f in &fields {
        assert!(readme.contains(&format!("`{f}`")), "README does not document `{f}`");
    }
    assert!(readme.contains("docs/schema/predictions.schema.json"));
}
