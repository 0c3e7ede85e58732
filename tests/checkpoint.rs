//! Checkpoint loading: the golden `.pth` fixtures, safetensors round trip through `uoais convert`,
//! strict loading, and every error path on crafted or damaged files.

use candle_core::{DType, Device, Tensor};
use std::io::Write;
use std::path::{Path, PathBuf};
use uoais_dev::listing::StateDictListing;
use uoais::checkpoint::{self, build_strict, CheckpointError, StateDict};
use uoais_dev::fixture::test_fixture_dir;

fn tiny(name: &str, file: &str) -> PathBuf {
    test_fixture_dir(name).join(file)
}

fn listing(file: &str) -> StateDictListing {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(file);
    StateDictListing::read(&p).expect("listing")
}

fn identical(a: &Tensor, b: &Tensor) -> bool {
    a.dims() == b.dims()
        && a.dtype() == b.dtype()
        && a.flatten_all().and_then(|t| t.to_dtype(DType::F64)).and_then(|t| t.to_vec1::<f64>()).ok()
            == b.flatten_all().and_then(|t| t.to_dtype(DType::F64)).and_then(|t| t.to_vec1::<f64>()).ok()
}

/// Loads a fixture and checks names against the full-size listing (same graph, narrower) and
/// every tensor against candle's independent pickle reader.
fn check_fixture(fixture: &str, listing_file: &str) -> StateDict {
    let path = tiny(fixture, "model_final.pth");
    let t0 = std::time::Instant::now();
    let sd = checkpoint::load_state_dict(&path).expect("load");
    println!("{fixture}: {} tensors, {} elements, loaded in {:?}", sd.len(), checkpoint::element_count(&sd), t0.elapsed());
    let l = listing(listing_file);
    let names: Vec<&str> = sd.keys().map(String::as_str).collect();
    let mut want: Vec<&str> = l.entries.iter().map(|e| e.name.as_str()).collect();
    want.sort();
    assert_eq!(names, want, "{fixture}: names differ from {listing_file}");
    for e in &l.entries {
        assert_eq!(sd[&e.name].dims().len(), e.shape.len(), "{}: rank", e.name);
        assert_eq!(sd[&e.name].dtype(), DType::F32, "{}", e.name);
    }
    let reference = candle_core::pickle::read_all_with_key(&path, Some("model")).expect("candle reader");
    assert_eq!(reference.len(), sd.len());
    for (name, t) in &reference {
        assert!(identical(&sd[name], t), "{fixture}: {name} differs from candle's reader");
    }
    sd
}

#[test]
fn tiny_rgbd_model_final_loads() {
    let sd = check_fixture("tiny_rgbd", "full_rgbd_state_dict.txt");
    assert_eq!(sd.len(), 650);
    // Narrow widths: stem 16, res2 32, FPN 32 (golden README); RGB-D fusion of res2 is 64 -> 32.
    assert_eq!(sd["backbone.fusion_layers.fusion_layer_2.weight"].dims(), &[32, 64, 1, 1]);
    assert_eq!(sd["backbone.bottom_up_rgb.stem.conv1.weight"].dims(), &[16, 3, 7, 7]);
    assert_eq!(sd["backbone.bottom_up_depth.stem.conv_1.weight"].dims(), &[16, 3, 7, 7]);
    assert_eq!(sd["roi_heads.occ_cls_mask_head.predictor.weight"].dims(), &[2, 32 * 7 * 7]);
    // The calibration pass made FrozenBN buffers non-trivial: running_var is positive, not all 1.
    let var = sd["backbone.bottom_up_rgb.stem.conv1.norm.running_var"].to_vec1::<f32>().unwrap();
    assert!(var.iter().all(|v| *v > 0.0) && var.iter().any(|v| (*v - 1.0).abs() > 1e-3));
}

#[test]
fn tiny_depth_model_final_loads() {
    let sd = check_fixture("tiny_depth", "full_depth_state_dict.txt");
    assert_eq!(sd.len(), 377);
    assert_eq!(sd["backbone.bottom_up.stem.conv1.weight"].dims(), &[16, 3, 7, 7]);
}

#[test]
fn optimizer_checkpoint_gives_the_same_model() {
    let plain = checkpoint::load_checkpoint(&tiny("tiny_rgbd", "model_final.pth"), "model").unwrap();
    let with_opt = checkpoint::load_checkpoint(&tiny("tiny_rgbd", "model_final_with_optimizer.pth"), "model").unwrap();
    assert_eq!(plain.keys, vec!["model", "trainer", "iteration"]);
    assert_eq!(with_opt.keys, vec!["model", "optimizer", "scheduler", "iteration"]);
    assert_eq!((plain.iteration, with_opt.iteration), (Some(1), Some(1)));
    assert_eq!(plain.model.len(), with_opt.model.len());
    for (name, t) in &plain.model {
        assert!(identical(t, &with_opt.model[name]), "{name} differs");
    }
}

#[test]
fn cgnet_checkpoint_loads_with_integer_buffers() {
    let sd = checkpoint::load_state_dict(&tiny("preprocess", "cgnet_random.pth")).unwrap();
    assert_eq!(sd.len(), 498);
    assert_eq!(sd["level1_0.conv.weight"].dims(), &[32, 4, 3, 3]);
    let counters: Vec<&Tensor> = sd.iter().filter(|(k, _)| k.ends_with("num_batches_tracked")).map(|(_, v)| v).collect();
    assert!(!counters.is_empty());
    for c in counters {
        assert_eq!(c.dtype(), DType::I64);
        assert_eq!(c.to_scalar::<i64>().unwrap(), 1);
    }
}

#[test]
fn convert_round_trips_through_safetensors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sub/model.safetensors");
    let input = tiny("tiny_rgbd", "model_final.pth");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_uoais"))
        .args(["convert", input.to_str().unwrap(), out.to_str().unwrap()])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{stdout} {}", String::from_utf8_lossy(&run.stderr));
    assert!(stdout.contains("650 tensors"), "{stdout}");
    let a = checkpoint::load_state_dict(&input).unwrap();
    let b = checkpoint::load_state_dict(&out).unwrap();
    assert_eq!(a.len(), b.len());
    for (k, t) in &a {
        assert!(identical(t, &b[k]), "{k}");
    }
    // Integer tensors keep their type through the round trip.
    let cg = checkpoint::load_state_dict(&tiny("preprocess", "cgnet_random.pth")).unwrap();
    let p = dir.path().join("cg.safetensors");
    checkpoint::save_safetensors(&p, &cg, Default::default()).unwrap();
    let back = checkpoint::load_state_dict(&p).unwrap();
    for (k, t) in &cg {
        assert!(identical(t, &back[k]), "{k}");
    }
    // A wrong --key is reported, not written.
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_uoais"))
        .args(["convert", input.to_str().unwrap(), dir.path().join("x.safetensors").to_str().unwrap(), "--key", "nope"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("no `nope` entry") && err.contains("model, trainer, iteration"), "{err}");
    assert!(!dir.path().join("x.safetensors").exists());
}

#[test]
fn truncated_checkpoint_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(tiny("tiny_rgbd", "model_final.pth")).unwrap();
    let p = dir.path().join("half.pth");
    std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    let e = checkpoint::load_state_dict(&p).unwrap_err();
    assert!(matches!(e, CheckpointError::Truncated { .. }), "{e}");
    assert!(e.to_string().contains("half.pth") && e.to_string().contains("truncated"), "{e}");

    // A bare pickle cut inside an opcode.
    let p = dir.path().join("cut.pkl");
    std::fs::write(&p, &NUMPY_PICKLE_BYTES()[..100]).unwrap();
    let e = checkpoint::load_state_dict(&p).unwrap_err();
    assert!(matches!(e, CheckpointError::Truncated { .. }), "{e}");
}

#[test]
fn random_bytes_are_not_a_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("noise.pth");
    let noise: Vec<u8> = (0..4096u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect();
    std::fs::write(&p, &noise).unwrap();
    let e = checkpoint::load_state_dict(&p).unwrap_err();
    assert!(matches!(e, CheckpointError::NotACheckpoint { .. }), "{e}");
    assert!(e.to_string().contains("noise.pth"), "{e}");
    let e = checkpoint::load_state_dict(&dir.path().join("absent.pth")).unwrap_err();
    assert!(matches!(e, CheckpointError::Io { .. }), "{e}");
}

#[test]
fn another_models_checkpoint_fails_strict_loading() {
    let path = tiny("preprocess", "cgnet_random.pth");
    let sd = checkpoint::load_state_dict(&path).unwrap();
    // A dummy "UOAIS" constructor: one name CG-Net has, two it lacks, one with the wrong shape.
    let e = checkpoint::StrictLoader::new(&sd)
        .checkpoint(path.display().to_string())
        .build(&Device::Cpu, |vb| {
            let a = vb.get((32, 4, 3, 3), "level1_0.conv.weight")?;
            let b = vb.pp("backbone").get((32, 64, 1, 1), "fpn_lateral2.weight")?;
            let c = vb.pp("roi_heads").get((2, 1568), "occ_cls_mask_head.predictor.weight")?;
            let d = vb.get((5,), "level1_0.bn.weight")?;
            Ok((a, b, c, d))
        })
        .unwrap_err();
    match &e {
        CheckpointError::Mismatch { checkpoint, missing, unexpected, misshaped } => {
            assert!(checkpoint.ends_with("cgnet_random.pth"));
            assert_eq!(missing, &vec!["backbone.fpn_lateral2.weight".to_string(), "roi_heads.occ_cls_mask_head.predictor.weight".to_string()]);
            assert_eq!(unexpected.len(), 498 - 2);
            assert!(unexpected.iter().all(|u| u != "level1_0.conv.weight"));
            assert_eq!(misshaped.len(), 1);
            assert_eq!((misshaped[0].name.as_str(), misshaped[0].expected.clone()), ("level1_0.bn.weight", vec![5]));
        }
        other => panic!("expected Mismatch, got {other}"),
    }
    let text = e.to_string();
    println!("{text}");
    assert!(text.contains("2 missing, 496 unexpected, 1 with a wrong shape"), "{text}");
    assert!(text.contains("... and 476 more"), "{text}");

    // The same dict through the plain entry point, with a constructor that fits it exactly.
    let all: Vec<(String, Vec<usize>)> = sd.iter().map(|(k, v)| (k.clone(), v.dims().to_vec())).collect();
    let ok = checkpoint::StrictLoader::new(&sd)
        .ignore_unexpected(|n| n.ends_with("num_batches_tracked"))
        .build(&Device::Cpu, |vb| {
            all.iter().filter(|(k, _)| !k.ends_with("num_batches_tracked")).map(|(k, s)| vb.get(s.as_slice(), k)).collect::<candle_core::Result<Vec<_>>>()
        })
        .unwrap();
    assert_eq!(ok.len(), 498 - sd.keys().filter(|k| k.ends_with("num_batches_tracked")).count());
    assert!(identical(&ok[0], &sd[&all[0].0]));
    let strict_err = build_strict(&sd, &Device::Cpu, |vb| vb.get((32, 4, 3, 3), "level1_0.conv.weight")).unwrap_err();
    assert!(matches!(strict_err, CheckpointError::Mismatch { ref missing, .. } if missing.is_empty()));
}

// ---------------------------------------------------------------------------------------------
// Crafted torch archives: a tiny pickle writer and zip builder.

#[derive(Default)]
struct Pickle(Vec<u8>);

impl Pickle {
    fn new() -> Self {
        Pickle(vec![0x80, 2])
    }
    fn op(mut self, bytes: &[u8]) -> Self {
        self.0.extend_from_slice(bytes);
        self
    }
    fn global(self, module: &str, name: &str) -> Self {
        self.op(format!("c{module}\n{name}\n").as_bytes())
    }
    fn str(mut self, s: &str) -> Self {
        self.0.push(b'X');
        self.0.extend_from_slice(&(s.len() as u32).to_le_bytes());
        self.0.extend_from_slice(s.as_bytes());
        self
    }
    fn int(mut self, i: i32) -> Self {
        self.0.push(b'J');
        self.0.extend_from_slice(&i.to_le_bytes());
        self
    }
    fn ints(mut self, v: &[i32]) -> Self {
        self.0.push(b'(');
        for &i in v {
            self = self.int(i);
        }
        self.op(b"t")
    }
    /// `_rebuild_tensor_v2(<storage key of element type>, offset, size, stride, False, OrderedDict())`.
    #[allow(clippy::too_many_arguments)]
    fn tensor(self, storage: &str, key: &str, location: &str, numel: i32, offset: i32, size: &[i32], stride: &[i32]) -> Self {
        self.global("torch._utils", "_rebuild_tensor_v2")
            .op(b"((")
            .str("storage")
            .global("torch", storage)
            .str(key)
            .str(location)
            .int(numel)
            .op(b"tQ")
            .int(offset)
            .ints(size)
            .ints(stride)
            .op(&[0x89])
            .global("collections", "OrderedDict")
            .op(b")R")
            .op(b"tR")
    }
}

fn torch_zip(dir: &Path, file: &str, top: &str, pickle: &[u8], records: &[(&str, Vec<u8>)]) -> PathBuf {
    let path = dir.join(file);
    let mut zip = zip::ZipWriter::new(std::fs::File::create(&path).unwrap());
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    zip.start_file(format!("{top}/data.pkl"), opts).unwrap();
    zip.write_all(pickle).unwrap();
    for (key, bytes) in records {
        zip.start_file(format!("{top}/data/{key}"), opts).unwrap();
        zip.write_all(bytes).unwrap();
    }
    zip.start_file(format!("{top}/version"), opts).unwrap();
    zip.write_all(b"3\n").unwrap();
    zip.finish().unwrap();
    path
}

fn f64_bytes(v: impl IntoIterator<Item = f64>) -> Vec<u8> {
    v.into_iter().flat_map(|x| x.to_le_bytes()).collect()
}

type TensorOps = Box<dyn FnOnce(Pickle) -> Pickle>;

/// `{"model": OrderedDict(name -> tensor pickle)}` plus `iteration`.
fn model_pickle(entries: Vec<(&str, TensorOps)>) -> Vec<u8> {
    let mut p = Pickle::new().op(b"}(").str("model").global("collections", "OrderedDict").op(b")R(");
    for (name, tensor) in entries {
        p = tensor(p.str(name));
    }
    p.op(b"u").str("iteration").int(7).op(b"u.").0
}

#[test]
fn strided_offset_cuda_and_f64_tensors_are_rebuilt() {
    let dir = tempfile::tempdir().unwrap();
    let pkl = model_pickle(vec![
        // A transposed 3x2 view of a 2x3 f64 storage starting at element 2, saved on the GPU.
        ("t", Box::new(|p: Pickle| p.tensor("DoubleStorage", "0", "cuda:0", 8, 2, &[3, 2], &[1, 3]))),
        // Shares the storage: a contiguous 1-d slice.
        ("s", Box::new(|p: Pickle| p.tensor("DoubleStorage", "0", "cuda:0", 8, 1, &[4], &[1]))),
        ("h", Box::new(|p: Pickle| p.tensor("HalfStorage", "1", "cpu", 2, 0, &[2], &[1]))),
        ("n", Box::new(|p: Pickle| p.tensor("LongStorage", "2", "cpu", 1, 0, &[], &[]))),
    ]);
    let half: Vec<u8> = [0x3c00u16, 0xc000].iter().flat_map(|h| h.to_le_bytes()).collect(); // 1.0, -2.0
    let records = [("0", f64_bytes((0..8).map(|i| i as f64))), ("1", half), ("2", 42i64.to_le_bytes().to_vec())];
    let p = torch_zip(dir.path(), "any.pth", "some_other_top_dir", &pkl, &records);
    let ck = checkpoint::load_checkpoint(&p, "model").unwrap();
    assert_eq!(ck.iteration, Some(7));
    let t = &ck.model["t"];
    assert_eq!((t.dims(), t.dtype()), (&[3usize, 2][..], DType::F32));
    // storage[2 + i*1 + j*3]: rows (2,5), (3,6), (4,7)
    assert_eq!(t.to_vec2::<f32>().unwrap(), vec![vec![2.0, 5.0], vec![3.0, 6.0], vec![4.0, 7.0]]);
    assert_eq!(ck.model["s"].to_vec1::<f32>().unwrap(), vec![1.0, 2.0, 3.0, 4.0]);
    assert_eq!(ck.model["h"].to_vec1::<f32>().unwrap(), vec![1.0, -2.0]);
    assert_eq!(ck.model["n"].to_scalar::<i64>().unwrap(), 42);
}

#[test]
fn storage_problems_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let pkl = model_pickle(vec![("w", Box::new(|p: Pickle| p.tensor("FloatStorage", "0", "cpu", 6, 1, &[2, 3], &[3, 1])))]);
    // 6 floats, but offset 1 + 2x3 needs 7.
    let p = torch_zip(dir.path(), "small.pth", "archive", &pkl, &[("0", vec![0u8; 24])]);
    let e = checkpoint::load_state_dict(&p).unwrap_err();
    match &e {
        CheckpointError::StorageTooSmall { tensor, available, needed, .. } => {
            assert_eq!((tensor.as_str(), *available, *needed), ("w", 6, 7));
        }
        other => panic!("expected StorageTooSmall, got {other}"),
    }
    assert!(e.to_string().contains("small.pth"), "{e}");

    let p = torch_zip(dir.path(), "nostorage.pth", "archive", &pkl, &[]);
    let e = checkpoint::load_state_dict(&p).unwrap_err();
    assert!(matches!(&e, CheckpointError::MissingStorage { tensor, record, .. } if tensor == "w" && record == "archive/data/0"), "{e}");
}

#[test]
fn foreign_global_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let evil = Pickle::new().op(b"}").str("model").global("os", "system").str("echo pwned").op(b"\x85R").op(b"s.").0;
    let p = torch_zip(dir.path(), "evil.pth", "archive", &evil, &[]);
    let e = checkpoint::load_state_dict(&p).unwrap_err();
    match &e {
        CheckpointError::ForbiddenGlobal { module, name, .. } => assert_eq!((module.as_str(), name.as_str()), ("os", "system")),
        other => panic!("expected ForbiddenGlobal, got {other}"),
    }
    let text = e.to_string();
    assert!(text.contains("os.system") && text.contains("evil.pth"), "{text}");
    // The same through STACK_GLOBAL (protocol 4 style).
    let evil = Pickle::new().op(b"}").str("model").str("builtins").str("eval").op(&[0x93]).str("1").op(b"\x85Rs.").0;
    let p = torch_zip(dir.path(), "evil2.pth", "archive", &evil, &[]);
    let e = checkpoint::load_state_dict(&p).unwrap_err();
    assert!(matches!(&e, CheckpointError::ForbiddenGlobal { module, name, .. } if module == "builtins" && name == "eval"), "{e}");
}

#[test]
fn dicts_without_a_model_are_rejected_and_bare_state_dicts_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let no_model = Pickle::new().op(b"}").str("weights").int(1).op(b"s.").0;
    let p = torch_zip(dir.path(), "nomodel.pth", "archive", &no_model, &[]);
    let e = checkpoint::load_state_dict(&p).unwrap_err();
    assert!(matches!(&e, CheckpointError::NoModelKey { key, keys, .. } if key == "model" && keys == "weights"), "{e}");

    let not_sd = Pickle::new().op(b"}").str("model").op(b"}").str("w").int(3).op(b"ss.").0;
    let p = torch_zip(dir.path(), "notsd.pth", "archive", &not_sd, &[]);
    let e = checkpoint::load_state_dict(&p).unwrap_err();
    assert!(matches!(&e, CheckpointError::NotAStateDict { detail, .. } if detail.contains("`w`")), "{e}");

    let bare = Pickle::new()
        .global("collections", "OrderedDict")
        .op(b")R")
        .str("w")
        .tensor("FloatStorage", "0", "cpu", 2, 0, &[2], &[1])
        .op(b"s.")
        .0;
    let bytes: Vec<u8> = [1.5f32, -3.0].iter().flat_map(|v| v.to_le_bytes()).collect();
    let p = torch_zip(dir.path(), "bare.pth", "bare", &bare, &[("0", bytes)]);
    let sd = checkpoint::load_state_dict(&p).unwrap();
    assert_eq!(sd["w"].to_vec1::<f32>().unwrap(), vec![1.5, -3.0]);
}

/// `pickle.dumps({"model": {"w": np.arange(6, dtype="<f8").reshape(2, 3), "b": np.array([1, -2], dtype=">i4")}}, protocol=2)`
/// as written by Python 3 / numpy 2 (the detectron2 model-zoo `.pkl` layout).
#[allow(non_snake_case)]
fn NUMPY_PICKLE_BYTES() -> Vec<u8> {
    const HEX: &str = "80027d710058050000006d6f64656c71017d7102285801000000777103636e756d70792e5f636f72652e6d756c746961727261790a5f7265636f6e7374727563740a7104636e756d70790a6e6461727261790a71054b00857106635f636f646563730a656e636f64650a7107580100000062710858060000006c6174696e31710986710a52710b87710c52710d284b014b024b0386710e636e756d70790a64747970650a710f5802000000663871108988877111527112284b0358010000003c71134e4e4e4affffffff4affffffff4b007471146289680758310000000000000000000000000000000000c3b03f000000000000004000000000000008400000000000001040000000000000144071156809867116527117747118625801000000627119680468054b0085711a680b87711b52711c284b014b0285711d680f58020000006934711e898887711f527120284b0358010000003e71214e4e4e4affffffff4affffffff4b0074712262896807580c00000000000001c3bfc3bfc3bfc3be712368098671245271257471266275732e";
    (0..HEX.len()).step_by(2).map(|i| u8::from_str_radix(&HEX[i..i + 2], 16).unwrap()).collect()
}

#[test]
fn numpy_pickle_loads() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("model.pkl");
    std::fs::write(&p, NUMPY_PICKLE_BYTES()).unwrap();
    let sd = checkpoint::load_state_dict(&p).unwrap();
    assert_eq!(sd["w"].to_vec2::<f32>().unwrap(), vec![vec![0.0, 1.0, 2.0], vec![3.0, 4.0, 5.0]]);
    // Big-endian int32 is byte-swapped and kept as an integer tensor.
    assert_eq!(sd["b"].dtype(), DType::I32);
    assert_eq!(sd["b"].to_vec1::<i32>().unwrap(), vec![1, -2]);
}

#[test]
fn corrupt_safetensors_header_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.safetensors");
    let mut sd = StateDict::new();
    sd.insert("a".into(), Tensor::arange(0f32, 4.0, &Device::Cpu).unwrap());
    checkpoint::save_safetensors(&good, &sd, Default::default()).unwrap();
    let mut bytes = std::fs::read(&good).unwrap();
    // Break the JSON header.
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    bytes[8 + n / 2] = b'\x01';
    let bad = dir.path().join("bad.safetensors");
    std::fs::write(&bad, &bytes).unwrap();
    let e = checkpoint::load_state_dict(&bad).unwrap_err();
    assert!(matches!(e, CheckpointError::BadSafetensors { .. }), "{e}");
    assert!(e.to_string().contains("bad.safetensors"), "{e}");
    // A header length pointing past the end of the file.
    let mut long = std::fs::read(&good).unwrap();
    long[..8].copy_from_slice(&(1u64 << 40).to_le_bytes());
    std::fs::write(&bad, &long).unwrap();
    let e = checkpoint::load_state_dict(&bad).unwrap_err();
    assert!(matches!(e, CheckpointError::BadSafetensors { .. }), "{e}");
    assert_eq!(checkpoint::load_state_dict(&good).unwrap()["a"].to_vec1::<f32>().unwrap(), vec![0.0, 1.0, 2.0, 3.0]);
}

#[test]
fn golden_listings_parse_and_split_params_from_buffers() {
    for (file, entries, params, buffers) in
        [("full_rgbd_state_dict.txt", 650, 111_521_433, 212_480), ("full_depth_state_dict.txt", 377, 76_921_561, 106_240)]
    {
        let l = listing(file);
        assert_eq!(l.entries.len(), entries, "{file}");
        assert_eq!((l.params, l.buffer_elements), (params, buffers), "{file}");
        // The FrozenBN rule reproduces the TOTAL line from the entries.
        assert_eq!(l.counted(), (params, buffers), "{file}");
    }
}

/// Loads the official RGB-D `model_final.pth` (not in the repository: research-only licence)
/// and checks every name and shape against the golden listing. Run it with
/// `UOAIS_FULL_RGBD_CHECKPOINT=<path> cargo test --release --test checkpoint -- --ignored`.
#[test]
#[ignore = "needs UOAIS_FULL_RGBD_CHECKPOINT=<the official RGB-D model_final.pth>"]
fn full_size_rgbd_checkpoint_matches_the_listing() {
    let path = std::env::var_os("UOAIS_FULL_RGBD_CHECKPOINT")
        .expect("set UOAIS_FULL_RGBD_CHECKPOINT to the official RGB-D model_final.pth");
    let t0 = std::time::Instant::now();
    let sd = checkpoint::load_state_dict(Path::new(&path)).unwrap();
    println!("loaded {} tensors in {:?}", sd.len(), t0.elapsed());
    let l = listing("full_rgbd_state_dict.txt");
    let got: Vec<checkpoint::RequestedTensor> =
        sd.iter().map(|(k, v)| checkpoint::RequestedTensor { name: k.clone(), shape: v.dims().to_vec() }).collect();
    let diff = uoais_dev::listing::compare_listing(&l, &got);
    assert!(diff.is_match(), "{diff}");
}
