//! The whole stage-by-stage parity harness (`uoais parity`) on both golden fixtures.
//! Override the folders with UOAIS_FIXTURE_TINY_RGBD / UOAIS_FIXTURE_TINY_DEPTH.

use uoais_dev::fixture::test_fixture_dir;

fn check(name: &str, min_checks: usize) {
    let dir = test_fixture_dir(name);
    let run = uoais_dev::parity::run(&dir, None).unwrap_or_else(|e| panic!("parity run on {}: {e:#}", dir.display()));
    println!("{}:\n{}", dir.display(), run.report.table());
    assert!(run.report.compared() >= min_checks, "only {} checks ran", run.report.compared());
    assert!(run.report.skipped().is_empty(), "a complete fixture skipped checks: {:?}", run.report.skipped());
    let problems = run.report.problems();
    assert!(problems.is_empty(), "out of tolerance:\n{}", problems.join("\n"));
}

#[test]
fn tiny_rgbd_every_stage_and_end_to_end() {
    check("tiny_rgbd", 80);
}

#[test]
fn tiny_depth_every_stage_and_end_to_end() {
    check("tiny_depth", 70);
}
