//! Written datasets (issue 5, "What it must show" 1 and 2): byte-identical for the same seed
//! whatever the thread count, read back by our UOAIS-Sim reader with the same pixels, and the
//! OSD-style layout follows the conventions of DATA.md §2.

use std::collections::BTreeMap;
use std::path::Path;
use uoais::data::uoais_sim::UoaisSimDataset;
use uoais::structures::rle::{Rle, RleJson};
use uoais::synth::png_out::quantise_depth;
use uoais::synth::writer_osd::image_name;
use uoais::synth::{generate, image_seed, write_dataset, DatasetOptions, Layout, SceneChoice, SynthConfig};

const N: u64 = 4;
const SEED: u64 = 11;

fn options(out: &Path, layout: Layout, threads: usize) -> DatasetOptions {
    DatasetOptions {
        out: out.to_path_buf(),
        num: N,
        seed: SEED,
        split: "val".into(),
        layout,
        config: SynthConfig { width: 160, height: 120, scene: SceneChoice::Mixed, min_objects: 3, max_objects: 12, ..SynthConfig::default() },
        threads: Some(threads),
        preview: 1,
        progress: false,
    }
}

/// Every file under `dir` (relative path → bytes).
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(p.strip_prefix(dir).unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

#[test]
fn uoais_sim_output_is_deterministic_and_reads_back() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let sa = write_dataset(&options(a.path(), Layout::UoaisSim, 1)).unwrap();
    let sb = write_dataset(&options(b.path(), Layout::UoaisSim, 2)).unwrap();
    let (fa, fb) = (files(a.path()), files(b.path()));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (k, v) in &fa {
        assert!(v == &fb[k], "{k} differs between 1 and 2 threads");
    }
    // colour + depth per image, the JSON, the occlusion relations and one preview panel.
    assert!(fa.contains_key("annotations/occlusion_order_val.json"));
    assert_eq!(fa.len() as u64, 2 * N + 3, "{:?}", fa.keys().collect::<Vec<_>>());
    assert_eq!(sa.instances, sb.instances);
    println!("{} images, {} instances, files: {:?}", sa.images, sa.instances, fa.keys().collect::<Vec<_>>());

    // Another seed: different images.
    let c = tempfile::tempdir().unwrap();
    write_dataset(&DatasetOptions { seed: SEED + 1, ..options(c.path(), Layout::UoaisSim, 2) }).unwrap();
    let fc = files(c.path());
    assert!(fa.iter().any(|(k, v)| k.ends_with(".png") && fc.get(k) != Some(v)));

    // Raw JSON: the fields the official loader reads, unique ids, category 1.
    let json: serde_json::Value = serde_json::from_slice(&fa["annotations/coco_anns_uoais_sim_val.json"]).unwrap();
    assert_eq!(json["categories"][0]["id"], 1);
    let anns = json["annotations"].as_array().unwrap();
    assert_eq!(anns.len() as u64, sa.instances);
    for (i, ann) in anns.iter().enumerate() {
        assert_eq!(ann["id"], i as u64 + 1);
        assert_eq!(ann["category_id"], 1);
        assert_eq!(ann["iscrowd"], 0);
        for key in ["segmentation", "visible_mask", "occluded_mask"] {
            let r: RleJson = serde_json::from_value(ann[key].clone()).unwrap();
            assert_eq!(r.size, [120, 160]);
            // Compressed counts (string), which is all the official loader accepts.
            assert!(ann[key]["counts"].is_string());
        }
        let rate = ann["occluded_rate"].as_f64().unwrap();
        assert!((0.0..1.0).contains(&rate));
        let amodal = Rle::from_json(&serde_json::from_value(ann["segmentation"].clone()).unwrap()).unwrap();
        assert_eq!(ann["area"].as_u64().unwrap(), amodal.area());
    }
    let images = json["images"].as_array().unwrap();
    assert_eq!(images.len() as u64, N);
    for (i, im) in images.iter().enumerate() {
        let f = im["file_name"].as_str().unwrap();
        assert!(f == format!("tabletop/color/{i:06}.png") || f == format!("bin/color/{i:06}.png"), "{f}");
        assert_eq!(im["depth_file_name"].as_str().unwrap(), f.replace("/color/", "/depth/"));
        assert_eq!((im["width"].as_u64(), im["height"].as_u64()), (Some(160), Some(120)));
    }

    // Our reader: same pixels as the generator produced.
    let ds = UoaisSimDataset::open(a.path(), "val").unwrap();
    let cfg = options(a.path(), Layout::UoaisSim, 1).config;
    assert_eq!(ds.len() as u64, N);
    for i in 0..ds.len() {
        let s = ds.get(i).unwrap();
        let g = generate(&cfg, image_seed(SEED, "val", i as u64));
        assert_eq!(s.image_id, i as u64 + 1);
        assert_eq!(s.colour, g.colour);
        assert_eq!(s.depth, quantise_depth(&g.depth, 1e-4), "depth PNG in 0.1 mm");
        assert_eq!(s.instances.len(), g.instances.len());
        for (r, t) in s.instances.iter().zip(&g.instances) {
            assert_eq!(r.amodal, t.amodal);
            assert_eq!(r.visible, t.visible);
            assert_eq!(r.occluded, t.occluded_mask());
            // serde_json's default float parser may be off by an ulp.
            assert!((r.occluded_rate - t.occluded_rate).abs() < 1e-12);
            assert_eq!(r.is_occluded, t.is_occluded());
            assert_eq!(r.bbox, t.bbox);
        }
    }
}

fn gray(path: &Path) -> (Vec<u16>, u32, u32) {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (w, h) = (img.width(), img.height());
    let v = match img {
        image::DynamicImage::ImageLuma8(b) => b.into_raw().into_iter().map(u16::from).collect(),
        image::DynamicImage::ImageLuma16(b) => b.into_raw(),
        other => panic!("{}: not grayscale ({:?})", path.display(), other.color()),
    };
    (v, w, h)
}

#[test]
fn osd_layout_matches_the_eval_conventions() {
    let dir = tempfile::tempdir().unwrap();
    let o = options(dir.path(), Layout::Osd, 2);
    write_dataset(&o).unwrap();
    let root = dir.path();
    let mut names: Vec<String> = std::fs::read_dir(root.join("image_color")).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(names.len() as u64, N);
    for sub in ["disparity", "annotation"] {
        let mut n: Vec<String> = std::fs::read_dir(root.join(sub)).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        n.sort();
        assert_eq!(n, names, "{sub} pairs with image_color by sorted name");
    }
    let mut occlusion_files = 0;
    for i in 0..N {
        let g = generate(&o.config, image_seed(SEED, "val", i));
        let name = image_name(i);
        assert!(!name.contains('_'));
        let (labels, w, h) = gray(&root.join("annotation").join(format!("{name}.png")));
        assert_eq!((w, h), (160, 120));
        let (depth, _, _) = gray(&root.join("disparity").join(format!("{name}.png")));
        assert_eq!(depth, quantise_depth(&g.depth, 1e-3), "disparity/ holds depth in mm");
        let rgb = image::open(root.join("image_color").join(format!("{name}.png"))).unwrap().to_rgb8().into_raw();
        assert_eq!(rgb, g.colour);
        for (k, inst) in g.instances.iter().enumerate() {
            let id = k as u16 + 1;
            for p in 0..labels.len() {
                assert_eq!(labels[p] == id, inst.visible[p] == 1, "label image vs visible mask");
            }
            let (am, _, _) = gray(&root.join("amodal_annotation").join(format!("{name}_{id}.png")));
            assert!(am.iter().zip(&inst.amodal).all(|(&a, &m)| (a > 0) == (m == 1)));
            let occ = root.join("occlusion_annotation").join(format!("{name}_{id}.png"));
            assert_eq!(occ.exists(), inst.occluded_rate >= 0.05, "occlusion file iff occluded");
            if occ.exists() {
                occlusion_files += 1;
                let (om, _, _) = gray(&occ);
                assert!(om.iter().zip(inst.occluded_mask()).all(|(&a, m)| (a > 0) == (m == 1)));
            }
        }
        // Background pixels (support, nothing) are 0; label values are exactly 0..=N.
        assert!(labels.iter().all(|&l| (l as usize) <= g.instances.len()));
        let amodal_files = std::fs::read_dir(root.join("amodal_annotation")).unwrap().filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().starts_with(&format!("{name}_"))).count();
        assert_eq!(amodal_files, g.instances.len());
    }
    assert!(occlusion_files > 0);
}
