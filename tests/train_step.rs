//! One whole training step of the tiny RGB-D model against the official deterministic step
//! (tests/fixtures/train_rgbd), through the harness of `uoais parity --train`: forward in
//! training mode, every loss term, backward (gradient norms of all 213 parameters with a
//! gradient, full gradients of 18 tensors), one SGD step (momentum buffers, parameters after).
//! Configuration from the step fixture, weights from tests/fixtures/tiny_rgbd.
//!
//! `cargo test --release --test train_step -- --nocapture`

use uoais_dev::fixture::test_fixture_dir;
use uoais_dev::parity::train_step::run_train_step;

#[test]
fn training_step_matches_the_official_step() {
    let report = run_train_step(&test_fixture_dir("train_rgbd"), &test_fixture_dir("tiny_rgbd"), false).unwrap();
    println!("{}", report.table());
    assert_eq!(report.with_gradient, 213, "parameters with a gradient (the reference has 213)");
    assert_eq!(report.grads.len(), 18, "full gradients compared");
    assert!(report.frozen_unchanged >= 1, "the frozen RGB stem is checked");
    let problems = report.problems();
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The README suggests feeding the reference proposals to remove box jitter; measured, the
/// gradients hardly move (head norms 3.5e-4, RGB/fusion/FPN 6.9e-4, depth branch 5.9e-4 either
/// way; loss_box_reg 2e-6 instead of 1.3e-5), so the remaining differences are not proposal
/// jitter. `cargo test --release --test train_step -- --ignored --nocapture`
#[test]
#[ignore = "a variant that only reports; the own-proposals step is the contract"]
fn training_step_with_reference_proposals() {
    let report = run_train_step(&test_fixture_dir("train_rgbd"), &test_fixture_dir("tiny_rgbd"), true).unwrap();
    println!("{}", report.table());
    assert!(report.worst_loss() <= 1e-4 && report.worst_param_after() <= 1e-5);
}
