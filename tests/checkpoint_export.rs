//! Checkpoint interchange with the official detectron2 code: export to the `torch.save`
//! `.pth` layout (`uoais convert IN OUT.pth`) and import of the Caffe2 model-zoo ImageNet
//! ResNet (`R-50.pkl`) as `uoais train --weights`.
//!
//! `cargo test --release --test checkpoint_export -- --nocapture`

use anyhow::{ensure, Context, Result};
use candle_core::{DType, Device, Tensor};
use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::process::Command;
use uoais::checkpoint::{self, StateDict};
use uoais::config::presets;
use uoais::predictor::Predictor;
use uoais_dev::fixture::test_fixture_dir;

fn tiny_pth() -> PathBuf {
    test_fixture_dir("tiny_rgbd").join("model_final.pth")
}

fn bits(t: &Tensor) -> Vec<u32> {
    t.flatten_all().unwrap().to_dtype(DType::F32).unwrap().to_vec1::<f32>().unwrap().iter().map(|v| v.to_bits()).collect()
}

fn assert_identical(a: &StateDict, b: &StateDict) {
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (k, t) in a {
        assert_eq!(t.dims(), b[k].dims(), "{k}: shape");
        assert_eq!(t.dtype(), b[k].dtype(), "{k}: dtype");
        assert!(bits(t) == bits(&b[k]), "{k}: values differ");
    }
}

/// (name, data offset, compression) of every record, in archive order.
fn records(path: &Path) -> Vec<(String, u64, zip::CompressionMethod)> {
    let mut z = zip::ZipArchive::new(std::fs::File::open(path).unwrap()).unwrap();
    (0..z.len())
        .map(|i| {
            let f = z.by_index(i).unwrap();
            (f.name().to_string(), f.data_start(), f.compression())
        })
        .collect()
}

#[test]
fn tiny_weights_round_trip_through_pth_and_load_strictly() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let original = checkpoint::load_checkpoint(&tiny_pth(), checkpoint::MODEL_KEY)?;
    let out = dir.path().join("model_final.pth");
    checkpoint::save_torch(&out, &original.model, Some(41))?;
    let back = checkpoint::load_checkpoint(&out, checkpoint::MODEL_KEY)?;
    assert_identical(&original.model, &back.model);
    assert_eq!(back.iteration, Some(41));
    assert_eq!(back.keys, ["model", "iteration"]);

    // torch.save's layout: stored records under archive/, data 64-byte aligned, version last.
    let recs = records(&out);
    println!("{} records, e.g. {:?}", recs.len(), &recs[..3]);
    assert_eq!(recs.len(), original.model.len() + 3);
    assert_eq!(recs[0].0, "archive/data.pkl");
    assert_eq!(recs.last().unwrap().0, "archive/version");
    for (name, start, method) in &recs {
        assert!(name.starts_with("archive/"), "{name}");
        assert_eq!(*method, zip::CompressionMethod::Stored, "{name} is compressed");
        assert_eq!(start % checkpoint::RECORD_ALIGNMENT as u64, 0, "{name}: data at offset {start}");
    }
    let mut z = zip::ZipArchive::new(std::fs::File::open(&out)?)?;
    let mut version = String::new();
    std::io::Read::read_to_string(&mut z.by_name("archive/version")?, &mut version)?;
    assert_eq!(version, "3\n");

    // The exported file is a complete model: strict loading succeeds.
    let cfg = presets::tiny_rgbd();
    Predictor::load(&cfg, &out, &Device::Cpu).context("strict load of the exported .pth")?;
    Ok(())
}

#[test]
fn integer_empty_and_scalar_tensors_round_trip() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let dev = Device::Cpu;
    let mut sd = StateDict::new();
    sd.insert("a.num_batches_tracked".into(), Tensor::new(7i64, &dev)?);
    sd.insert("b.weight".into(), Tensor::arange(0f32, 24.0, &dev)?.reshape((2, 3, 4))?);
    sd.insert("c.counts".into(), Tensor::new(&[3u8, 255, 0], &dev)?);
    sd.insert("d.empty".into(), Tensor::zeros((0, 5), DType::F32, &dev)?);
    let out = dir.path().join("mixed.pth");
    checkpoint::save_torch(&out, &sd, None)?;
    let back = checkpoint::load_checkpoint(&out, "model")?;
    assert_eq!(back.iteration, None);
    assert_eq!(back.model["a.num_batches_tracked"].dtype(), DType::I64);
    assert_eq!(back.model["a.num_batches_tracked"].to_scalar::<i64>()?, 7);
    assert_eq!(back.model["b.weight"].to_vec3::<f32>()?, sd["b.weight"].to_vec3::<f32>()?);
    assert_eq!(back.model["c.counts"].to_vec1::<u8>()?, vec![3, 255, 0]);
    assert_eq!(back.model["d.empty"].dims(), &[0, 5]);

    // No torch storage for u32: refused with the tensor's name, and nothing is written.
    sd.insert("e.ids".into(), Tensor::new(&[1u32, 2], &dev)?);
    let bad = dir.path().join("bad.pth");
    let e = checkpoint::save_torch(&bad, &sd, None).unwrap_err().to_string();
    println!("{e}");
    assert!(e.contains("e.ids") && e.contains("U32"), "{e}");
    assert!(!bad.exists());
    Ok(())
}

/// `uoais convert` both ways: .pth → .safetensors → .pth keeps tensors and iteration.
#[test]
fn convert_cli_exports_pth_from_safetensors() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let st = dir.path().join("w.safetensors");
    let pth = dir.path().join("w.pth");
    for (i, o) in [(tiny_pth(), st.clone()), (st.clone(), pth.clone())] {
        let r = Command::new(env!("CARGO_BIN_EXE_uoais")).arg("convert").arg(&i).arg(&o).output()?;
        println!("{}{}", String::from_utf8_lossy(&r.stdout), String::from_utf8_lossy(&r.stderr));
        ensure!(r.status.success(), "convert {} {} failed", i.display(), o.display());
    }
    let original = checkpoint::load_checkpoint(&tiny_pth(), "model")?;
    let back = checkpoint::load_checkpoint(&pth, "model")?;
    assert_identical(&original.model, &back.model);
    assert_eq!(back.iteration, original.iteration);
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Caffe2 model-zoo ImageNet weights (`R-50.pkl`): a Python-2 pickle of numpy float32 arrays.

/// Caffe2 blob name of a detectron2 ResNet trunk tensor (the inverse of the import mapping).
fn caffe2_name(d2: &str) -> Option<String> {
    let (module, param) = d2.rsplit_once('.')?;
    let (module, bn) = match module.strip_suffix(".norm") {
        Some(m) => (m, true),
        None => (module, false),
    };
    let suffix = match (bn, param) {
        (false, "weight") => "w",
        (true, "weight") => "bn_s",
        (true, "bias") => "bn_b",
        _ => return None,
    };
    if module == "stem.conv1" {
        return Some(if bn { format!("res_conv1_{suffix}") } else { format!("conv1_{suffix}") });
    }
    let parts: Vec<&str> = module.split('.').collect();
    let branch = match *parts.get(2)? {
        "conv1" => "branch2a",
        "conv2" => "branch2b",
        "conv3" => "branch2c",
        "shortcut" => "branch1",
        _ => return None,
    };
    Some(format!("{}_{}_{branch}_{suffix}", parts[0], parts[1]))
}

/// A Python 2 `cPickle.dump(dict(name -> float32 ndarray), f, 2)`, as the model zoo's files are.
fn caffe2_pickle(blobs: &[(String, Vec<usize>, Vec<f32>)]) -> Vec<u8> {
    let mut p = vec![0x80, 2, b'}', b'('];
    let short = |p: &mut Vec<u8>, s: &[u8]| {
        p.push(b'U');
        p.push(s.len() as u8);
        p.extend_from_slice(s);
    };
    let int = |p: &mut Vec<u8>, v: i32| {
        p.push(b'J');
        p.extend_from_slice(&v.to_le_bytes());
    };
    for (name, shape, data) in blobs {
        short(&mut p, name.as_bytes());
        p.extend_from_slice(b"cnumpy.core.multiarray\n_reconstruct\ncnumpy\nndarray\nK\x00\x85");
        short(&mut p, b"b");
        p.extend_from_slice(b"\x87R(K\x01(");
        for &d in shape {
            int(&mut p, d as i32);
        }
        p.extend_from_slice(b"tcnumpy\ndtype\n");
        short(&mut p, b"f4");
        p.extend_from_slice(b"K\x00K\x01\x87R(K\x03");
        short(&mut p, b"<");
        p.extend_from_slice(b"NNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00tb\x89");
        let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        p.push(b'T');
        p.extend_from_slice(&(bytes.len() as u32).to_le_bytes());
        p.extend_from_slice(&bytes);
        p.extend_from_slice(b"tb");
    }
    p.extend_from_slice(b"u.");
    p
}

#[test]
fn caffe2_resnet_initialises_the_rgb_branch() -> Result<()> {
    let cfg = presets::tiny_rgbd();
    let prefix = "backbone.bottom_up_rgb.";
    // The RGB trunk's affine tensors at the tiny model's widths, values made distinct.
    let reference = checkpoint::load_state_dict(&tiny_pth())?;
    let mut blobs = Vec::new();
    let mut expected: HashMap<String, Vec<f32>> = HashMap::new();
    for (k, t) in &reference {
        let Some(rest) = k.strip_prefix(prefix) else { continue };
        let Some(c2) = caffe2_name(rest) else { continue };
        let n = t.elem_count();
        let data: Vec<f32> = (0..n).map(|i| ((i * 7 + blobs.len() * 13) % 97) as f32 / 97.0 - 0.4).collect();
        expected.insert(k.clone(), data.clone());
        blobs.push((c2, t.dims().to_vec(), data));
    }
    ensure!(blobs.iter().any(|b| b.0 == "res_conv1_bn_s") && blobs.iter().any(|b| b.0 == "res2_0_branch1_w"));
    blobs.push(("fc1000_w".into(), vec![3, 4], vec![0.5; 12]));
    blobs.push(("fc1000_b".into(), vec![3], vec![0.5; 3]));
    blobs.push(("res2_0_branch2a_w_momentum".into(), vec![2], vec![9.0; 2]));
    println!("{} Caffe2 blobs", blobs.len());
    let dir = tempfile::tempdir()?;
    let pkl = dir.path().join("R-50.pkl");
    std::fs::write(&pkl, caffe2_pickle(&blobs))?;

    let loaded = checkpoint::load_state_dict(&pkl)?;
    let init = uoais::train::pretrained::initial_weights(loaded.into_iter().collect(), &cfg)?;
    let got: BTreeSet<&String> = init.keys().collect();
    let want: BTreeSet<&String> = expected.keys().collect();
    assert_eq!(got, want, "mapped names");

    // Built into the training store: the affine terms come from the file, the statistics the
    // file lacks are FrozenBN's legacy defaults (mean 0, var 1), the depth branch is untouched.
    let store = std::sync::Arc::new(uoais::train::params::ParamStore::new(init, &cfg, Some(uoais::train::rng::seeded(7, 1)), &Device::Cpu));
    uoais::train::model_train::RebuildingModel::new(&cfg, uoais::train::params::var_builder(store.clone()))?;
    assert!(store.unused_loaded().is_empty(), "unused: {:?}", store.unused_loaded());
    let sd = store.state_dict();
    for (k, v) in &expected {
        assert_eq!(&sd[k].flatten_all()?.to_vec1::<f32>()?, v, "{k}");
    }
    let stats: Vec<&String> = sd.keys().filter(|k| k.starts_with(prefix) && k.contains("running_")).collect();
    ensure!(!stats.is_empty());
    for k in stats {
        let want = if k.ends_with("running_var") { 1.0 } else { 0.0 };
        assert!(sd[k].flatten_all()?.to_vec1::<f32>()?.iter().all(|&x| x == want), "{k}");
    }
    let depth_stem = "backbone.bottom_up_depth.stem.conv_1.weight";
    assert_ne!(sd[depth_stem].flatten_all()?.to_vec1::<f32>()?, reference[depth_stem].flatten_all()?.to_vec1::<f32>()?);
    Ok(())
}
