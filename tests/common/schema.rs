//! Validation of the predictions JSON the tests write against docs/schema/predictions.schema.json.
//! Used (`common::schema`) by every test that writes predictions files.



use std::path::Path;
use std::sync::OnceLock;

pub fn schema_path() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/schema/predictions.schema.json")
}

fn validator() -> &'static jsonschema::Validator {
    static V: OnceLock<jsonschema::Validator> = OnceLock::new();
    V.get_or_init(|| {
        let text = std::fs::read_to_string(schema_path()).expect("docs/schema/predictions.schema.json");
        let schema: serde_json::Value = serde_json::from_str(&text).expect("the schema is JSON");
        jsonschema::draft202012::new(&schema).expect("the schema is a valid draft 2020-12 schema")
    })
}

/// The schema violations of `v`, one line each (empty: valid).
pub fn violations(v: &serde_json::Value) -> Vec<String> {
    validator().iter_errors(v).map(|e| format!("{}: {e}", e.instance_path())).collect()
}

/// Panics, naming the file and every violation, unless `path` holds a valid predictions file.
pub fn assert_valid_predictions(path: &Path) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: not JSON: {e}", path.display()));
    let bad = violations(&v);
    assert!(bad.is_empty(), "{} does not follow {}:\n{}", path.display(), schema_path().display(), bad.join("\n"));
}

/// Validates every `.json` below `dir` (recursively); returns how many were checked.
pub fn assert_valid_predictions_below(dir: &Path) -> usize {
    let mut n = 0;
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                n += assert_valid_predictions_below(&p);
            } else if p.extension().is_some_and(|x| x == "json") {
                assert_valid_predictions(&p);
                n += 1;
            }
        }
    }
    n
}

fn report_validator() -> &'static jsonschema::Validator {
    static V: OnceLock<jsonschema::Validator> = OnceLock::new();
    V.get_or_init(|| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/schema/eval_report.schema.json");
        let text = std::fs::read_to_string(&path).expect("docs/schema/eval_report.schema.json");
        let schema: serde_json::Value = serde_json::from_str(&text).expect("the report schema is JSON");
        jsonschema::draft202012::new(&schema).expect("the report schema is a valid draft 2020-12 schema")
    })
}

/// The violations of `v` against docs/schema/eval_report.schema.json (empty: valid).
pub fn report_violations(v: &serde_json::Value) -> Vec<String> {
    report_validator().iter_errors(v).map(|e| format!("{}: {e}", e.instance_path())).collect()
}

/// Panics, naming the file and every violation, unless `path` holds a valid `uoais eval` report.
pub fn assert_valid_report(path: &Path) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: not JSON: {e}", path.display()));
    let bad = report_violations(&v);
    assert!(bad.is_empty(), "{} does not follow docs/schema/eval_report.schema.json:\n{}", path.display(), bad.join("\n"));
}
