// Colour and depth images (PNG / JPEG bytes) through the input readers and their checks.
#![no_main]
use libfuzzer_sys::fuzz_target;
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::as_file(data, "png");
    let _ = uoais::preprocess::read_rgb(&path);
    let _ = uoais::preprocess::read_depth_with(&path, &uoais::preprocess::DepthOptions::default());
});
