//! Mangled evaluation inputs (saved predictions, COCO ground truth and results, UOAIS-Sim
//! annotations) never panic: every error names the file.

use serde_json::{json, Value};
use uoais_dev::fixture::test_fixture_dir;

mod common;
use common::mutants::*;

/// A valid saved-predictions file of a 24×32 image with two instances.
fn sample_predictions() -> Value {
    use uoais::structures::bin_mask::{BinMask, Rect};
    let (h, w) = (24, 32);
    let m = |y0, x0, y1, x1| uoais::output::predictions::encode_mask(&BinMask::from_fn(h, w, Rect { y0, x0, y1, x1 }, |_, _| true));
    let inst = |b: [f64; 4], s: f64, occ: bool, v, a| json!({"box": b, "score": s, "occluded": occ, "occlusion_score": 0.7, "visible_mask": v, "amodal_mask": a});
    json!({
        "image": "x.png", "height": h, "width": w,
        "instances": [
            inst([2.0, 3.0, 12.0, 14.0], 0.9, true, json!(m(3, 2, 10, 12)), json!(m(3, 2, 14, 12))),
            inst([10.0, 1.0, 30.0, 20.0], 0.8, false, json!(m(1, 10, 20, 30)), json!(m(1, 10, 20, 30))),
        ],
        "foreground": m(0, 0, 24, 32),
    })
}

#[test]
fn saved_predictions_mangled() {
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    let good = sample_predictions();
    let f = write(tmp.path(), "x.json", good.to_string().as_bytes());
    assert!(uoais::eval::image::ImagePred::from_predictions(&uoais::output::predictions::ImagePredictions::read(&f).unwrap(), None, "x").is_ok());
    let mut cases = json_mutants(&good, 300, 10);
    cases.extend(byte_mutants(good.to_string().as_bytes(), 20, 40, 11).into_iter().filter_map(|(l, b)| serde_json::from_slice(&b).ok().map(|v| (l, v))));
    // Sizes and RLEs that agree with each other but lie: zero-length runs (pycocotools' toBbox
    // wraps around on them), h·w overflowing to 0, an image too large to allocate.
    let counts = |c: Vec<u32>, h: usize, w: usize| uoais::structures::rle::Rle { height: h, width: w, counts: c }.to_counts_string();
    let sized = |h: u64, w: u64, c: String| {
        let mut v = good.clone();
        v["height"] = json!(h);
        v["width"] = json!(w);
        let m = json!({"size": [h, w], "counts": c});
        v["foreground"] = m.clone();
        for i in 0..2 {
            v["instances"][i]["visible_mask"] = m.clone();
            v["instances"][i]["amodal_mask"] = m.clone();
        }
        v
    };
    cases.push(("4x4 masks with zero-length runs [0, 0, 16]".into(), sized(4, 4, counts(vec![0, 0, 16], 4, 4))));
    cases.push(("4x4 masks with zero-length runs [0, 0, 3, 0, 13]".into(), sized(4, 4, counts(vec![0, 0, 3, 0, 13], 4, 4))));
    cases.push(("4x4 masks with zero-length runs [5, 0, 0, 0, 11]".into(), sized(4, 4, counts(vec![5, 0, 0, 0, 11], 4, 4))));
    cases.push(("2^32 x 2^32 image, empty counts".into(), sized(1 << 32, 1 << 32, String::new())));
    cases.push(("2^32 x 2^32 image, counts [0]".into(), sized(1 << 32, 1 << 32, counts(vec![0], 1, 1))));
    cases.push(("100000 x 100000 image, all background".into(), sized(100_000, 100_000, counts(vec![u32::MAX, u32::MAX, 1_410_065_410], 1, 1))));
    for (label, v) in cases {
        let f = write(tmp.path(), "x.json", v.to_string().as_bytes());
        let read = p.run(&format!("{label} (read)"), Some(&f), || uoais::output::predictions::ImagePredictions::read(&f));
        if let Some(pred) = read {
            // What the OSD / OCID metrics do with the file next.
            let what = pred.describe("x");
            let img = p.run(&format!("{label} (decode)"), Some(&f), || uoais::eval::image::ImagePred::from_predictions(&pred, Some(0.5), &what));
            if let Some(img) = img {
                p.run::<_, String>(&format!("{label} (paint)"), None, || Ok(uoais::eval::visible::paint_prediction(&img)));
            }
        }
    }
    p.finish("saved predictions");
}

#[test]
fn coco_files_mangled() {
    let c = test_fixture_dir("metrics").join("coco/c01");
    let (gt, dets) = (read_json(&c.join("gt.json")), read_json(&c.join("dets.json")));
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    use uoais::data::coco::{load_results, read_results};
    use uoais::eval::coco::{evaluate, CocoApi, CocoGt, IouType};
    let run_eval = |p: &mut Panics, label: &str, gt_v: &Value, dets_v: &Value| {
        let gf = write(tmp.path(), "gt.json", gt_v.to_string().as_bytes());
        let df = write(tmp.path(), "dets.json", dets_v.to_string().as_bytes());
        let g = p.run(&format!("{label} (gt)"), Some(&gf), || CocoGt::from_file(&gf, "segmentation", CocoApi::Uoais, &|_| true));
        let d = p.run(&format!("{label} (dets)"), Some(&df), || read_results(&df));
        if let (Some(g), Some(d)) = (g, d) {
            if let Some(dt) = p.run(&format!("{label} (loadRes)"), None, || load_results(&g, d, CocoApi::Uoais)) {
                for iou in [IouType::Segm, IouType::Bbox] {
                    p.run::<_, String>(&format!("{label} (evaluate {iou:?})"), None, || Ok(evaluate(&g, &dt, iou, CocoApi::Uoais)));
                }
            }
        }
    };
    for (label, v) in json_mutants(&gt, 90, 12) {
        run_eval(&mut p, &format!("gt {label}"), &v, &dets);
    }
    for (label, v) in json_mutants(&dets, 90, 13) {
        run_eval(&mut p, &format!("dets {label}"), &gt, &v);
    }
    p.finish("coco files");
}

#[test]
fn uoais_sim_annotations_mangled() {
    let root = test_fixture_dir("tiny_rgbd").join("tiny_dataset/UOAIS-Sim");
    let ann = read_json(&root.join("annotations/coco_anns_uoais_sim_train.json"));
    let images = root.join("train");
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    let mut cases = json_mutants(&ann, 100, 14);
    cases.extend(byte_mutants(ann.to_string().as_bytes(), 30, 30, 15).into_iter().map(|(l, b)| (l, serde_json::from_slice(&b).unwrap_or(Value::Null))));
    for (label, v) in cases {
        let f = write(tmp.path(), "coco_anns_uoais_sim_train.json", v.to_string().as_bytes());
        let ds = p.run(&format!("{label} (open)"), Some(&f), || uoais::data::uoais_sim::UoaisSimDataset::from_files(&f, &images));
        if let Some(ds) = ds {
            for i in 0..ds.len() {
                p.run(&format!("{label} (sample {i})"), None, || ds.get(i));
            }
        }
    }
    p.finish("uoais-sim annotations");
}
