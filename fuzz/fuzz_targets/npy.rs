// `.npy` depth arrays: the header parser and the depth reader.
#![no_main]
use libfuzzer_sys::fuzz_target;
mod common;

fuzz_target!(|data: &[u8]| {
    let _ = uoais::preprocess::npy::parse_npy(data);
    let _ = uoais::preprocess::read_depth_with(&common::as_file(data, "npy"), &uoais::preprocess::DepthOptions::default());
});
