//! docs/schema/predictions.schema.json: a valid draft 2020-12 schema that accepts every field
//! the writer can emit (each documented there and in the README) and refuses malformed files.
//! The tests that write predictions (infer_cli, cli_usability, eval_model, eval_predictions,
//! eval_errors, output) validate their files against it through `tests/common/schema.rs`.

mod common;
use common::schema as schema_common;

use serde_json::{json, Value};
use uoais::output::predictions::{encode_mask, ImagePredictions, InstancePrediction};
use uoais::structures::bin_mask::{BinMask, Rect};

/// An occlusion graph with every field and optional field present.
fn graph() -> uoais::OcclusionGraph {
    use uoais::scene::{BrokenCycle, OcclusionEdge, RejectedEdge};
    let edge = |a, b, broken| OcclusionEdge { occluder: a, occludee: b, pixels: 40, fraction: 0.5, depth_gap_mm: Some(12.5), confidence: 0.6, cycle_broken: broken };
    uoais::OcclusionGraph {
        num_instances: 3,
        edges: vec![edge(0, 1, false), edge(1, 2, false), edge(2, 0, true)],
        layers: vec![0, 1, 2],
        broken_cycles: vec![BrokenCycle { cycle: vec![0, 1, 2], removed: [2, 0], rule: "lowest confidence".into() }],
        rejected: vec![RejectedEdge { occluder: 1, occludee: 0, pixels: 25, reason: "reverse".into(), depth_gap_mm: None }],
        used_depth: true,
        options: uoais::GraphOptions::default(),
    }
}

/// A geometry section with every optional field present.
fn geometry() -> uoais::scene::SceneGeometry {
    use uoais::scene::{InstanceGeometry, Intrinsics, PlaneOptions, SceneGeometry, TablePlane};
    SceneGeometry {
        intrinsics: Intrinsics { fx: 600.0, fy: 600.0, cx: 16.0, cy: 12.0 },
        instances: vec![InstanceGeometry { centroid_m: Some([0.01, -0.02, 0.7]), extent_m: Some([0.05, 0.04, 0.03]), points: 70, amodal_visible_ratio: Some(1.4) }],
        table_plane: Some(TablePlane { normal: [0.0, -0.6, -0.8], d: 0.7, inliers: 400, points: 768, removed_instances: 0, options: PlaneOptions::default() }),
    }
}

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
    let p = ImagePredictions { image: "x.png".into(), height: h, width: w, instances: vec![inst], foreground: Some(m(0, 0, 24, 32)), occlusion_graph: Some(graph()), geometry: Some(geometry()), source: None };
    serde_json::to_value(&p).unwrap()
}

#[test]
fn every_field_the_writer_emits_is_in_the_schema() {
    let v = full();
    assert!(schema_common::violations(&v).is_empty(), "{:?}", schema_common::violations(&v));
    // Optional fields left out: still valid.
    let mut minimal = v.clone();
    minimal.as_object_mut().unwrap().remove("foreground");
    minimal.as_object_mut().unwrap().remove("occlusion_graph");
    minimal.as_object_mut().unwrap().remove("geometry");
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
        ("graph edge without pixels", remove(&["occlusion_graph", "edges", "0", "pixels"])),
        ("graph layer negative", set(&["occlusion_graph", "layers"], json!([-1, 0, 1]))),
        ("graph rejection of unknown reason", set(&["occlusion_graph", "rejected", "0", "reason"], json!("maybe"))),
        ("centroid of 2 numbers", set(&["geometry", "instances", "0", "centroid_m"], json!([0.1, 0.2]))),
        ("plane without normal", remove(&["geometry", "table_plane", "normal"])),
        ("graph without options", remove(&["occlusion_graph", "options"])),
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
