// Saved predictions (the infer JSON) and their RLE masks, decoded as the evaluation does.
#![no_main]
use libfuzzer_sys::fuzz_target;
mod common;

fuzz_target!(|data: &[u8]| {
    if let Ok(p) = uoais::output::predictions::ImagePredictions::read(&common::as_file(data, "json")) {
        let _ = uoais::eval::image::ImagePred::from_predictions(&p, Some(0.5), "fuzz");
    }
    if let Ok(j) = serde_json::from_slice::<uoais::structures::RleJson>(data) {
        if let Ok(r) = uoais::structures::Rle::from_json(&j) {
            let _ = uoais::structures::BitMask::from_rle(&r);
        }
    }
});
