//! Bad checkpoints never panic: truncated, bit-flipped and crafted `.pth` archives (lying tensor
//! descriptions, absurd views) give an error that names the file. Mutations are pseudo-random
//! with fixed seeds (`tests/common/mutants.rs`), so a failure names a reproducible case.

use std::path::Path;

mod common;
use common::mutants::*;

/// The records of a torch zip archive, in order.
fn zip_records(path: &Path) -> Vec<(String, Vec<u8>)> {
    use std::io::Read;
    let mut z = zip::ZipArchive::new(std::fs::File::open(path).unwrap()).unwrap();
    (0..z.len())
        .map(|i| {
            let mut f = z.by_index(i).unwrap();
            let mut b = Vec::new();
            f.read_to_end(&mut b).unwrap();
            (f.name().to_string(), b)
        })
        .collect()
}

fn write_zip(path: &Path, records: &[(String, Vec<u8>)]) {
    use std::io::Write;
    let mut w = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, bytes) in records {
        w.start_file(name.as_str(), opts).unwrap();
        w.write_all(bytes).unwrap();
    }
    w.finish().unwrap();
}

/// Offsets of the integer arguments (BININT1 `K`, BININT2 `M`, BININT `J`) of a pickle: the
/// sizes, strides, offsets and storage sizes of the tensors.
fn pickle_int_args(p: &[u8]) -> Vec<(usize, usize)> {
    // A rough scan: good enough to find mostly real opcodes in a torch pickle.
    let mut out = Vec::new();
    for i in 0..p.len().saturating_sub(5) {
        match p[i] {
            b'K' if p[i + 2] == b'K' || p[i + 2] == 0x86 || p[i + 2] == 0x85 || p[i + 2] == b't' => out.push((i + 1, 1)),
            b'M' if matches!(p[i + 3], b'K' | b'M' | 0x86 | 0x85 | b't' | b'J') => out.push((i + 1, 2)),
            b'J' if matches!(p[i + 5], b'K' | b'M' | 0x86 | 0x85 | b't' | b'J') => out.push((i + 1, 4)),
            _ => {}
        }
    }
    out
}

#[test]
fn checkpoint_truncations_and_flips() {
    let src = tiny_checkpoint();
    let bytes = std::fs::read(&src).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    // Each damaged-but-complete archive is read in full (the record CRCs catch the damage).
    for (label, b) in byte_mutants(&bytes, 24, 14, 1) {
        let f = write(tmp.path(), "model.pth", &b);
        p.run(&format!("model_final.pth {label}"), Some(&f), || uoais::checkpoint::load_state_dict(&f));
    }
    // The same bytes as a bare pickle and as safetensors (neither has a checksum).
    let records = zip_records(&src);
    let pkl = &records.iter().find(|(n, _)| n.ends_with("data.pkl")).unwrap().1;
    for (k, (label, b)) in byte_mutants(pkl, 40, 160, 2).into_iter().enumerate() {
        if k % 4 == 0 {
            let f = write(tmp.path(), "model.pkl", &b);
            p.run(&format!("data.pkl {label}"), Some(&f), || uoais::checkpoint::load_state_dict(&f));
        }
        p.run(&format!("unpickle {label}"), None, || uoais::checkpoint::pickle::unpickle(&b));
    }
    // A small state dict keeps the safetensors cases cheap.
    let state: uoais::checkpoint::StateDict = uoais::checkpoint::load_state_dict(&src).unwrap().into_iter().take(40).collect();
    let st = tmp.path().join("model.safetensors");
    uoais::checkpoint::save_safetensors(&st, &state, Default::default()).unwrap();
    let st_bytes = std::fs::read(&st).unwrap();
    // Damage concentrated in the JSON header, where the shapes and offsets are.
    let header_len = 8 + u64::from_le_bytes(st_bytes[..8].try_into().unwrap()) as usize;
    let mut head_mutants = byte_mutants(&st_bytes[..header_len], 30, 60, 3);
    head_mutants.iter_mut().for_each(|(_, h)| h.extend_from_slice(&st_bytes[header_len..]));
    for (label, b) in head_mutants {
        let f = write(tmp.path(), "model.safetensors", &b);
        p.run(&format!("safetensors {label}"), Some(&f), || uoais::checkpoint::load_state_dict(&f));
    }
    p.finish("checkpoint bytes");
}

/// Rewrites the integers of the tensor descriptions (size, stride, offset, numel) inside a
/// well-formed archive: the pickle stays valid, so materialisation sees lying shapes.
#[test]
fn checkpoint_lying_tensor_descriptions() {
    let src = tiny_checkpoint();
    let records = zip_records(&src);
    let pkl_index = records.iter().position(|(n, _)| n.ends_with("data.pkl")).unwrap();
    let pkl = records[pkl_index].1.clone();
    let ints = pickle_int_args(&pkl);
    assert!(ints.len() > 100, "found only {} integer arguments", ints.len());
    // Storages of the first tensors only: the integers changed belong to them, later tensors
    // then miss their storage (an error too), and the archive stays small.
    let top = uoais::checkpoint::pickle::unpickle(&pkl).unwrap();
    let Some(uoais::checkpoint::pickle::Value::Dict(items)) = top.get("model") else { panic!("no model dict") };
    let first: std::collections::HashSet<String> = items
        .iter()
        .take(40)
        .filter_map(|(_, v)| match v {
            uoais::checkpoint::pickle::Value::Tensor(t) => Some(format!("data/{}", t.storage.key)),
            _ => None,
        })
        .collect();
    let small: Vec<(String, Vec<u8>)> = records.iter().filter(|(n, _)| !n.contains("/data/") || first.iter().any(|k| n.ends_with(k.as_str()))).cloned().collect();
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = Rng(4);
    let mut p = Panics::default();
    let evil: [u32; 8] = [0, 1, 2, 255, 65535, 0x7fff_ffff, 0xffff_ffff, 0x8000_0000];
    for case in 0..80 {
        let mut b = pkl.clone();
        // Early tensors matter most: they are materialised before any missing storage stops us.
        let (at, width) = ints[rng.below(ints.len().min(400))];
        let v = evil[rng.below(evil.len())];
        b[at..at + width].copy_from_slice(&v.to_le_bytes()[..width]);
        let mut recs = small.clone();
        let i = recs.iter().position(|(n, _)| n.ends_with("data.pkl")).unwrap();
        recs[i].1 = b;
        let f = tmp.path().join("lying.pth");
        write_zip(&f, &recs);
        p.run(&format!("case {case}: integer at {at} set to {v}"), Some(&f), || uoais::checkpoint::load_state_dict(&f));
    }
    p.finish("checkpoint tensor descriptions");
}

/// A torch zip pickle `{"model": {"w": tensor}}` whose one tensor views storage `0`
/// (FloatStorage of `numel` elements) with the given offset, size and stride.
fn tensor_pickle(offset: i64, size: &[i64], stride: &[i64], numel: i64) -> Vec<u8> {
    let s = |t: &str| {
        let mut b = vec![b'X'];
        b.extend_from_slice(&(t.len() as u32).to_le_bytes());
        b.extend_from_slice(t.as_bytes());
        b
    };
    // LONG1 with 8 bytes: any i64.
    let int = |v: i64| {
        let mut b = vec![0x8a, 8];
        b.extend_from_slice(&v.to_le_bytes());
        b
    };
    let tuple = |vals: &[i64]| {
        let mut b = vec![b'('];
        vals.iter().for_each(|&v| b.extend(int(v)));
        b.push(b't');
        b
    };
    let mut p = vec![0x80, 2, b'}'];
    p.extend(s("model"));
    p.push(b'}');
    p.extend(s("w"));
    p.extend_from_slice(b"ctorch._utils\n_rebuild_tensor_v2\n(");
    p.push(b'(');
    p.extend(s("storage"));
    p.extend_from_slice(b"ctorch\nFloatStorage\n");
    p.extend(s("0"));
    p.extend(s("cpu"));
    p.extend(int(numel));
    p.extend_from_slice(b"tQ");
    p.extend(int(offset));
    p.extend(tuple(size));
    p.extend(tuple(stride));
    p.push(0x89);
    p.extend_from_slice(b"ccollections\nOrderedDict\n)RtRss.");
    p
}

#[test]
fn checkpoint_crafted_views() {
    let tmp = tempfile::tempdir().unwrap();
    let f = tmp.path().join("crafted.pth");
    let storage: Vec<u8> = (0..6).flat_map(|v| (v as f32).to_le_bytes()).collect();
    let mut p = Panics::default();
    let zip = |pkl: Vec<u8>| write_zip(&f, &[("archive/data.pkl".into(), pkl), ("archive/data/0".into(), storage.clone())]);
    zip(tensor_pickle(0, &[2, 3], &[3, 1], 6));
    let ok = uoais::checkpoint::load_state_dict(&f).unwrap();
    assert_eq!(ok["w"].to_vec2::<f32>().unwrap(), vec![vec![0.0, 1.0, 2.0], vec![3.0, 4.0, 5.0]]);
    zip(tensor_pickle(0, &[3, 2], &[1, 3], 6));
    assert_eq!(uoais::checkpoint::load_state_dict(&f).unwrap()["w"].to_vec2::<f32>().unwrap(), vec![vec![0.0, 3.0], vec![1.0, 4.0], vec![2.0, 5.0]]);
    let cases: [(&str, i64, &[i64], &[i64]); 10] = [
        ("an empty view far past the storage", 1 << 40, &[0], &[1]),
        ("an empty 2-d view far past the storage", i64::MAX, &[3, 0], &[1, 1]),
        ("2^31 x 2^31 elements broadcast from one (stride 0)", 0, &[1 << 31, 1 << 31], &[0, 0]),
        ("2^62 elements broadcast from one (stride 0)", 0, &[1 << 62], &[0]),
        ("2^40 elements (4 TB) broadcast from one (stride 0)", 0, &[1 << 20, 1 << 20], &[0, 0]),
        ("size and stride of different length", 0, &[2, 3], &[3]),
        ("a view past the end", 1, &[2, 3], &[3, 1]),
        ("a stride that overflows", 0, &[2, 2], &[i64::MAX, i64::MAX]),
        ("a negative offset", -1, &[1], &[1]),
        ("a negative size", 0, &[-1], &[1]),
    ];
    for (label, offset, size, stride) in cases {
        zip(tensor_pickle(offset, size, stride, 6));
        p.run(label, Some(&f), || uoais::checkpoint::load_state_dict(&f));
    }
    p.finish("crafted tensor views");
}
