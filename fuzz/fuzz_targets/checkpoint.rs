// Checkpoints of every kind the loader sniffs: torch zip (.pth), bare pickles (.pkl), safetensors.
#![no_main]
use libfuzzer_sys::fuzz_target;
mod common;

fuzz_target!(|data: &[u8]| {
    for ext in ["pth", "pkl", "safetensors"] {
        let _ = uoais::checkpoint::load_state_dict(&common::as_file(data, ext));
    }
});
