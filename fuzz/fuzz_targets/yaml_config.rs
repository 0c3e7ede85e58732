// Model configs: detectron2 / official YAML files (without `_BASE_` files next to them).
#![no_main]
use libfuzzer_sys::fuzz_target;
mod common;

fuzz_target!(|data: &[u8]| {
    let _ = uoais::config::yaml::load_yaml(&common::as_file(data, "yaml"));
});
