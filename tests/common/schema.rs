//! Validation of the predictions JSON the tests write against docs/schema/predictions.schema.json.
//! Used (`common::schema`) by every test that writes predictions files.



use std::path::Path;
use std::sync::OnceLock;

pub fn schema_path() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/schema/predictions.schema.json")
}

/// A draft 2020-12 validator of the schema file at `path`.
fn compile(path: &Path) -> jsonschema::Validator {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let schema: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()));
    jsonschema::draft202012::new(&schema).unwrap_or_else(|e| panic!("{} is not a valid draft 2020-12 schema: {e}", path.display()))
}

fn validator() -> &'static jsonschema::Validator {
    static V: OnceLock<jsonschema::Validator> = OnceLock::new();
    V.get_or_init(|| compile(&schema_path()))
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
    V.get_or_init(|| compile(&Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/schema/eval_report.schema.json")))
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

/// Another schema of docs/schema by file stem: `plan`, `train_metrics`, `order_report`, `eval_report`.
fn named(schema: &str) -> &'static jsonschema::Validator {
    static PLAN: OnceLock<jsonschema::Validator> = OnceLock::new();
    static TRAIN: OnceLock<jsonschema::Validator> = OnceLock::new();
    static ORDER: OnceLock<jsonschema::Validator> = OnceLock::new();
    let path = |stem: &str| Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("docs/schema/{stem}.schema.json"));
    match schema {
        "plan" => PLAN.get_or_init(|| compile(&path("plan"))),
        "train_metrics" => TRAIN.get_or_init(|| compile(&path("train_metrics"))),
        "order_report" => ORDER.get_or_init(|| compile(&path("order_report"))),
        "eval_report" => report_validator(),
        other => panic!("no schema docs/schema/{other}.schema.json in the test helpers"),
    }
}

fn assert_value_follows(v: &serde_json::Value, schema: &str, what: &str) {
    let bad: Vec<String> = named(schema).iter_errors(v).map(|e| format!("{}: {e}", e.instance_path())).collect();
    assert!(bad.is_empty(), "{what} does not follow docs/schema/{schema}.schema.json:\n{}", bad.join("\n"));
}

/// Panics unless the JSON file `path` follows docs/schema/`schema`.schema.json.
pub fn assert_follows(path: &Path, schema: &str) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: not JSON: {e}", path.display()));
    assert_value_follows(&v, schema, &path.display().to_string());
}

/// Panics unless every line of the JSON-lines file `path` follows the schema; returns the rows.
pub fn assert_rows_follow(path: &Path, schema: &str) -> usize {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut n = 0;
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let v: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{} line {}: not JSON: {e}", path.display(), i + 1));
        assert_value_follows(&v, schema, &format!("{} line {}", path.display(), i + 1));
        n += 1;
    }
    n
}
