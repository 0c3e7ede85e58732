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
