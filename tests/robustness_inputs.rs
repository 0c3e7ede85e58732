//! Truncated and flipped colour / depth PNGs and `.npy` files with lying headers never panic:
//! every error names the file.

use uoais_dev::fixture::test_fixture_dir;

mod common;
use common::mutants::*;

#[test]
fn png_inputs_truncated_and_flipped() {
    let t = test_fixture_dir("tiny_rgbd");
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    for (name, seed) in [("rgb.png", 7u64), ("depth.png", 8)] {
        let bytes = std::fs::read(t.join(name)).unwrap();
        // The header chunks (IHDR: width, height, bit depth, colour type) get extra attention.
        let mut m = byte_mutants(&bytes, 15, 15, seed);
        m.extend(byte_mutants(&bytes[..64], 0, 30, seed + 100).into_iter().map(|(l, mut h)| {
            h.extend_from_slice(&bytes[64..]);
            (format!("header {l}"), h)
        }));
        for (label, b) in m {
            let f = write(tmp.path(), name, &b);
            p.run(&format!("{name} {label} read_rgb"), Some(&f), || uoais::preprocess::read_rgb(&f));
            p.run(&format!("{name} {label} read_depth"), Some(&f), || uoais::preprocess::read_depth(&f, uoais::preprocess::DepthScale::Auto));
            p.run(&format!("{name} {label} read_label_png"), Some(&f), || uoais::data::png::read_label_png(&f));
            p.run(&format!("{name} {label} read_mask_png"), Some(&f), || uoais::data::png::read_mask_png(&f));
        }
    }
    p.finish("png inputs");
}

/// A `.npy` file with the given header text and payload.
fn npy(header: &str, payload: &[u8]) -> Vec<u8> {
    let mut h = header.to_string();
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(h.len() as u16).to_le_bytes());
    out.extend_from_slice(h.as_bytes());
    out.extend_from_slice(payload);
    out
}

#[test]
fn npy_lying_headers() {
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    let payload: Vec<u8> = (0..64u16).flat_map(|v| (600 + v).to_le_bytes()).collect();
    let headers = [
        "{'descr': '<u2', 'fortran_order': False, 'shape': (8, 8), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (4294967296, 4294967296), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (4294967297, 4294967296), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (18446744073709551615, 2), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (3037000500, 3037000500, 1), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (99999999999999999999999, 1), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (-8, 8), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (0, 8), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (8, 8, 3), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (16, 16), }",
        "{'descr': '<f8', 'fortran_order': False, 'shape': (8, 8), }",
        "{'descr': '<u1', 'fortran_order': False, 'shape': (8, 8), }",
        "{'descr': '<u16', 'fortran_order': False, 'shape': (8, 8), }",
        "{'descr': '<c8', 'fortran_order': False, 'shape': (2, 2), }",
        "{'descr': '', 'fortran_order': False, 'shape': (8, 8), }",
        "{'descr': '<f4', 'fortran_order': True, 'shape': (4, 4), }",
        "{'descr': '<u2', 'shape': (8, 8), }",
        "{'descr': '<u2', 'fortran_order': False, 'shape': (8, 8",
        "{'descr': '<u2', 'fortran_order': False, 'shape': ((((8, 8), }",
        "{'shape': (8, 8), 'descr': '<u2', 'fortran_order': False}",
        "",
    ];
    for (k, h) in headers.iter().enumerate() {
        let f = write(tmp.path(), "depth.npy", &npy(h, &payload));
        p.run(&format!("header {k}: {h}"), Some(&f), || uoais::preprocess::read_depth(&f, uoais::preprocess::DepthScale::Auto));
    }
    // A header length pointing past the end, and one-byte files.
    let mut long = npy(headers[0], &payload);
    long[8..10].copy_from_slice(&u16::MAX.to_le_bytes());
    let mut v2 = npy(headers[0], &payload);
    v2[6] = 2;
    for (label, b) in [("header length 65535", long), ("version 2 with a v1 header", v2), ("magic only", b"\x93NUMPY".to_vec())] {
        let f = write(tmp.path(), "depth.npy", &b);
        p.run(label, Some(&f), || uoais::preprocess::read_depth(&f, uoais::preprocess::DepthScale::Auto));
    }
    for (label, b) in byte_mutants(&npy(headers[0], &payload), 20, 80, 9) {
        let f = write(tmp.path(), "depth.npy", &b);
        p.run(&format!("npy {label}"), Some(&f), || uoais::preprocess::read_depth(&f, uoais::preprocess::DepthScale::Auto));
    }
    p.finish("npy");
}
