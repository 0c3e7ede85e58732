//! Mangled YAML configs never panic: every error names the file.

use uoais_dev::fixture::test_fixture_dir;

mod common;
use common::mutants::*;

#[test]
fn yaml_mangled() {
    let src = test_fixture_dir("tiny_rgbd").join("config.yaml");
    let text = std::fs::read_to_string(&src).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    for (label, b) in byte_mutants(text.as_bytes(), 30, 60, 5) {
        let f = write(tmp.path(), "config.yaml", &b);
        p.run(&format!("config.yaml {label}"), Some(&f), || uoais::config::yaml::load_yaml(&f));
    }
    // Line-level: a value replaced by something of the wrong type or range.
    let tokens = [
        "-1", "0", "1e999", ".nan", "-.inf", "99999999999999999999", "[]", "[[[", "(1,", "'(1, 2'", "\"((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((1))\"",
        "{a: 1}", "null", "True", "''", "[640, -480]", "[0, 0]", "[1e30, 1e30]", "[.nan, .nan, .nan, .nan, .nan, .nan]",
        "[[], []]", "[[0.0]]", "*anchor", "&a [1, *a]", "!!binary AAAA",
    ];
    let lines: Vec<&str> = text.lines().collect();
    let mut rng = Rng(6);
    for case in 0..150 {
        let mut l: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        let i = rng.below(l.len());
        let tok = rng.pick(&tokens);
        match l[i].split_once(':') {
            Some((k, _)) => l[i] = format!("{k}: {tok}"),
            None => l[i] = format!("{} {tok}", l[i]),
        }
        let f = write(tmp.path(), "config.yaml", l.join("\n").as_bytes());
        p.run(&format!("case {case}: line {} = {}", i + 1, l[i]), Some(&f), || uoais::config::yaml::load_yaml(&f));
    }
    let deep = format!("MODEL:\n  WEIGHTS: \"{}1{}\"\n", "(".repeat(200_000), ")".repeat(200_000));
    let f = write(tmp.path(), "deep.yaml", deep.as_bytes());
    p.run("a string of 200 000 nested parentheses", Some(&f), || uoais::config::yaml::load_yaml(&f));
    p.finish("yaml");
}
