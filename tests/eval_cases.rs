//! Every metric case of the golden metrics folder reproduces every number of its
//! `expected.json` (1e-12 relative, NaN where the official code gives NaN), and the dataset
//! aggregate equals `dataset_expected.json`. The folder is `$UOAIS_METRICS_DIR` if set, else
//! `tests/fixtures/metrics` (`$UOAIS_FIXTURE_METRICS` also works).

use uoais_dev::fixture::metrics_dir;
use uoais_dev::metric_cases::cases::{dataset_json, list_cases, read_case, score_case};
use uoais_dev::metric_cases::compare::compare_json;
use uoais::eval::Quirks;

const REL: f64 = 1e-12;


fn check_folder(sub: &str) -> (Vec<uoais_dev::metric_cases::cases::Case>, Vec<uoais_dev::metric_cases::cases::CaseResult>) {
    let dir = metrics_dir().join(sub);
    let mut cases = Vec::new();
    let mut results = Vec::new();
    let mut failures = Vec::new();
    for p in list_cases(&dir).expect("list cases") {
        let case = read_case(&p).unwrap_or_else(|e| panic!("{}: {e:#}", p.display()));
        let r = score_case(&case, Quirks::Official);
        let ours = uoais_dev::metric_cases::cases::case_json(&case, &r);
        let expected: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p.join("expected.json")).unwrap()).unwrap();
        let d = compare_json(&expected, &ours, REL);
        println!("{sub}/{}: {} numbers, max rel diff {:.2e}, {} mismatches", case.name, d.numbers, d.max_rel, d.mismatches.len());
        for m in d.mismatches.iter().take(8) {
            println!("    {m}");
        }
        if !d.ok() {
            failures.push(case.name.clone());
        }
        cases.push(case);
        results.push(r);
    }
    assert!(!cases.is_empty(), "no cases in {}", dir.display());
    assert!(failures.is_empty(), "cases differing from expected.json: {failures:?}");
    (cases, results)
}

#[test]
fn cases_and_dataset_aggregate_match_official() {
    let (cases, results) = check_folder("cases");
    let ours = dataset_json(&cases, &results);
    let path = metrics_dir().join("dataset_expected.json");
    let expected: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let d = compare_json(&expected, &ours, REL);
    println!("dataset aggregate: {} numbers, max rel diff {:.2e}", d.numbers, d.max_rel);
    for m in &d.mismatches {
        println!("    {m}");
    }
    assert!(d.ok(), "dataset aggregate differs from {}", path.display());
}

#[test]
fn extra_cases_match_official() {
    check_folder("extra");
}
