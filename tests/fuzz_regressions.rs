//! Inputs the fuzz targets (fuzz/) flagged, kept as regression cases: each must give a clear
//! result, never a panic.

use std::path::PathBuf;

fn case(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz").join(name)
}

/// A 643-byte JPEG that declares 65288×255 pixels (the `image` target's slowest input: a
/// 16.6-megapixel decode). It reads, and the pair check then names both sizes.
#[test]
fn tiny_jpeg_declaring_a_huge_image() {
    reads_at_its_declared_size("jpeg_65288x255.jpg", (65288, 255));
}

/// The image reads at the size it declares, or is refused with an error naming the file.
fn reads_at_its_declared_size(name: &str, (width, height): (usize, usize)) {
    match uoais::read_rgb(&case(name)) {
        Ok(img) => assert_eq!((img.width, img.height), (width, height)),
        Err(e) => assert!(e.to_string().contains(name), "{e}"),
    }
}

/// A config dump mutated into many unknown keys (the `yaml_config` target's slowest input):
/// refused, a bounded number explained with their nearest valid key and the rest counted.
#[test]
fn config_with_many_unknown_keys() {
    let path = case("config_many_unknown_keys.yaml");
    let e = format!("{:#}", uoais::config::yaml::load_yaml(&path).unwrap_err());
    assert!(e.contains("config keys are not valid") || e.contains("unknown key"), "{e}");
    assert!(e.contains("config_many_unknown_keys.yaml"), "{e}");
    let explained = e.matches("nearest valid key").count();
    assert!((1..=20).contains(&explained), "{explained} keys explained: {e}");
}

/// 2026-12-23's `image` finding: another 643-byte JPEG, declaring 1032×23808 pixels (24.6
/// megapixels; 12.8 s under ASan on a loaded machine, 0.25 CPU-s in release). It reads, and the
/// pair check then names both sizes.
#[test]
fn tiny_jpeg_declaring_a_tall_image() {
    reads_at_its_declared_size("jpeg_1032x23808.jpg", (1032, 23808));
}

/// 2026-12-23's `yaml_config` finding: a full config dump mutated into 45 unknown keys (2.2 s
/// under ASan, 0.04 s in release): refused, the count named, at most 20 keys explained with their nearest valid key.
#[test]
fn config_with_45_unknown_keys() {
    let path = case("config_45_unknown_keys.yaml");
    let e = format!("{:#}", uoais::config::yaml::load_yaml(&path).unwrap_err());
    assert!(e.contains("45 config keys are not valid"), "{e}");
    assert!(e.contains("config_45_unknown_keys.yaml"), "{e}");
    let explained = e.matches("nearest valid key").count();
    assert!((1..=20).contains(&explained), "{explained} keys explained (at most 20): {e}");
}
