// Object meshes for the synthetic data: OBJ text and PLY (ASCII and binary).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = uoais::synth::mesh_io::parse_obj(text);
    }
    let _ = uoais::synth::mesh_io::parse_ply(data);
});
