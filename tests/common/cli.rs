//! Running the `uoais` binary from a test.

use std::path::Path;
use std::process::{Command, Output};

/// `uoais ARGS…`, with its output echoed (shown when the test fails).
pub fn uoais(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_uoais")).args(args).output().expect("cannot run the uoais binary");
    println!("$ uoais {}\n{}{}", args.join(" "), String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    out
}

/// A path as a command-line argument.
pub fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}
