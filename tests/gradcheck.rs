//! Autograd against central finite differences in f64, module by module, on the tiny RGB-D
//! model and the fixture's own stage inputs (`uoais parity DIR --gradients` prints the table).

use uoais_dev::fixture::test_fixture_dir;

/// f64 autograd and f64 central differences (h = 1e-6) agree to ~1e-7 where no ReLU or clip
/// boundary lies within h of a sampled activation.
const TOL: f64 = 1e-5;

#[test]
fn every_module_matches_finite_differences() {
    let results = uoais_dev::gradcheck::run(&test_fixture_dir("tiny_rgbd")).unwrap();
    println!("{}", uoais_dev::gradcheck::table(&results));
    assert_eq!(results.len(), 8, "modules checked");
    for r in &results {
        assert!(r.tensors > 0 && !r.samples.is_empty(), "{}: nothing sampled", r.module);
        assert!(r.scale > 0.0, "{}: every gradient is zero", r.module);
        assert!(r.worst_error() <= TOL, "{}: {:?} off by {:.2e}", r.module, r.worst(), r.worst_error());
    }
}

/// Issue 16 §1: the whole training loss of the golden step (every loss term, the mask / box /
/// anchor targets, the GT-appended proposals, training's batch-level F_B indexing) in f64,
/// autograd against central differences for the largest-gradient element of one trainable
/// tensor per module (`uoais parity tiny_rgbd --train train_rgbd --gradients` checks more).
#[test]
fn the_whole_training_loss_matches_finite_differences() {
    use uoais_dev::gradcheck_loss::{run, table, MODULES, DEFAULT_STEP, TOLERANCE};
    let c = run(&test_fixture_dir("tiny_rgbd"), &test_fixture_dir("train_rgbd"), 1, DEFAULT_STEP).unwrap();
    println!("{}", table(&c));
    assert_eq!(c.modules.len(), MODULES.len(), "every module has trainable tensors");
    let names: Vec<&str> = c.losses.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, uoais::train::losses::LOSS_ORDER, "the seven official terms");
    // The f64 forward is the official step's: its total within the reference's own spread.
    let (_, reference) = uoais_dev::parity::step_fixture::StepFixture::open(&test_fixture_dir("train_rgbd")).unwrap().losses().unwrap();
    assert!(((c.total_loss - reference) / reference).abs() < 1e-5, "total {} vs reference {reference}", c.total_loss);
    for m in &c.modules {
        assert!(!m.samples.is_empty() && m.scale > 0.0, "{}: nothing sampled or every gradient zero", m.module);
        assert!(m.worst_error() <= TOLERANCE, "{}: {:?} off by {:.2e}", m.module, m.worst(), m.worst_error());
    }
}
