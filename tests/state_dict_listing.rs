//! Building the full-size presets requests exactly the names and shapes of the official
//! state dicts (tests/fixtures/full_*_state_dict.txt, with their parameter totals).

use candle_core::Device;
use uoais_dev::listing::{compare_listing, StateDictListing};
use uoais::checkpoint::{record_shapes, Fill};
use uoais::config::presets;
use uoais::modeling::uoais_net::UoaisNet;
use uoais_dev::fixture::test_fixture_dir;

fn check(cfg: uoais::config::UoaisConfig, listing_file: &str, entries: usize) {
    let path = test_fixture_dir("").join(listing_file);
    let listing = StateDictListing::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (_net, requested) = record_shapes(&Device::Cpu, Fill::Zeros, |vb| UoaisNet::load(&cfg, vb)).expect("build");
    assert_eq!(requested.len(), entries);
    let diff = compare_listing(&listing, &requested);
    println!("{listing_file}: {diff}");
    assert!(diff.is_match(), "{diff}");
}

#[test]
fn full_rgbd_preset_matches_official_state_dict() {
    check(presets::rgbd(), "full_rgbd_state_dict.txt", 650);
}

#[test]
fn full_depth_preset_matches_official_state_dict() {
    check(presets::depth(), "full_depth_state_dict.txt", 377);
}
