//! Malformed inputs give errors that name the file and the problem — never a panic — and the
//! `uoais eval*` commands report them.

mod common;
use common::schema as schema_common;

use uoais_dev::fixture::metrics_dir;
use image::{ImageBuffer, Luma};
use std::path::{Path, PathBuf};
use std::process::Command;
use uoais_dev::metric_cases::cases::{list_cases, read_case};
use uoais::data::coco::{load_results, read_results};
use uoais::eval::coco::{CocoApi, CocoGt};
use uoais::eval::dataset::{evaluate_dataset, saved_predictions, Dataset, DatasetKind, EvalOptions};
use uoais_dev::metric_cases::osd_export::write_osd_layout;
use uoais::eval::Quirks;


/// A 3-image OSD folder with predictions, from the first metric cases.
fn osd_folder(tmp: &Path) -> (PathBuf, PathBuf) {
    let cases: Vec<_> = list_cases(&metrics_dir().join("cases")).unwrap().iter().take(3).map(|p| read_case(p).unwrap()).collect();
    let (root, preds) = (tmp.join("osd"), tmp.join("preds"));
    write_osd_layout(&cases, 1, &root, &preds).unwrap();
    assert!(schema_common::assert_valid_predictions_below(&preds) > 0);
    (root, preds)
}

fn run_osd(root: &Path, preds: &Path) -> anyhow::Result<()> {
    let ds = Dataset::open(DatasetKind::Osd, root, None, Quirks::Official)?;
    let mut p = saved_predictions(preds);
    evaluate_dataset(&ds, &mut p, &EvalOptions { quirks: Quirks::Official, score_thresh: None, progress: false }).map(|_| ())
}

fn err_text(r: anyhow::Result<()>) -> String {
    let e = r.expect_err("expected an error");
    let s = format!("{e:#}");
    println!("error: {s}");
    s
}

#[test]
fn osd_missing_annotation_names_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let (root, preds) = osd_folder(tmp.path());
    let victim = root.join("annotation/001.png");
    std::fs::remove_file(&victim).unwrap();
    let e = err_text(run_osd(&root, &preds));
    assert!(e.contains("missing annotation") && e.contains(&victim.display().to_string()));
}

#[test]
fn osd_wrong_size_label_image_names_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let (root, preds) = osd_folder(tmp.path());
    let victim = root.join("annotation/002.png");
    ImageBuffer::<Luma<u8>, Vec<u8>>::new(320, 240).save(&victim).unwrap();
    let e = err_text(run_osd(&root, &preds));
    assert!(e.contains(&victim.display().to_string()) && e.contains("320x240"));
    // an amodal mask of the wrong size too
    let (root2, preds2) = osd_folder(&tmp.path().join("b"));
    let amodal = std::fs::read_dir(root2.join("amodal_annotation")).unwrap().next().unwrap().unwrap().path();
    ImageBuffer::<Luma<u8>, Vec<u8>>::new(64, 48).save(&amodal).unwrap();
    let e = err_text(run_osd(&root2, &preds2));
    assert!(e.contains(&amodal.display().to_string()));
}

#[test]
fn osd_duplicate_object_ids_and_bad_names() {
    let tmp = tempfile::tempdir().unwrap();
    let (root, preds) = osd_folder(tmp.path());
    let src = root.join("amodal_annotation/000_1.png");
    std::fs::copy(&src, root.join("amodal_annotation/000_01.png")).unwrap();
    let e = err_text(run_osd(&root, &preds));
    assert!(e.contains("appears twice") && e.contains("000_"));
    std::fs::remove_file(root.join("amodal_annotation/000_01.png")).unwrap();
    std::fs::copy(&src, root.join("amodal_annotation/000_x.png")).unwrap();
    let e = err_text(run_osd(&root, &preds));
    assert!(e.contains("000_x.png"));
}

#[test]
fn bad_predictions_name_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let (root, preds) = osd_folder(tmp.path());
    // bad RLE counts
    let f = preds.join("001.json");
    let text = std::fs::read_to_string(&f).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["instances"][0]["amodal_mask"]["counts"] = serde_json::json!("0 bad");
    std::fs::write(&f, v.to_string()).unwrap();
    let e = err_text(run_osd(&root, &preds));
    assert!(e.contains(&f.display().to_string()) && e.contains("bad RLE counts"));
    // counts summing to the wrong size
    v["instances"][0]["amodal_mask"]["counts"] = serde_json::json!("9");
    std::fs::write(&f, v.to_string()).unwrap();
    assert!(err_text(run_osd(&root, &preds)).contains("RLE counts sum"));
    // not JSON at all
    std::fs::write(&f, "{not json").unwrap();
    assert!(err_text(run_osd(&root, &preds)).contains(&f.display().to_string()));
    // missing file
    std::fs::remove_file(&f).unwrap();
    let e = err_text(run_osd(&root, &preds));
    assert!(e.contains("no predictions") && e.contains(&f.display().to_string()));
}

#[test]
fn ocid_wrong_size_label_image() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = tmp.path().join("ARID20/table/top/seq07");
    for d in ["rgb", "depth", "label"] {
        std::fs::create_dir_all(seq.join(d)).unwrap();
    }
    ImageBuffer::<Luma<u8>, Vec<u8>>::new(64, 48).save(seq.join("rgb/f.png")).unwrap();
    ImageBuffer::<Luma<u16>, Vec<u16>>::new(64, 48).save(seq.join("depth/f.png")).unwrap();
    ImageBuffer::<Luma<u8>, Vec<u8>>::new(32, 48).save(seq.join("label/f.png")).unwrap();
    let ds = Dataset::open(DatasetKind::Ocid, tmp.path(), None, Quirks::Official).unwrap();
    let Dataset::Ocid(v) = &ds else { panic!() };
    assert_eq!(v[0].key, "ARID20/table/top/seq07/f");
    assert!(v[0].table);
    let e = v[0].load_gt().expect_err("wrong size");
    assert!(format!("{e:#}").contains("label/f.png"));
    std::fs::remove_file(seq.join("depth/f.png")).unwrap();
    let e = Dataset::open(DatasetKind::Ocid, tmp.path(), None, Quirks::Official).expect_err("missing depth");
    assert!(format!("{e:#}").contains("depth/f.png"));
    assert!(Dataset::open(DatasetKind::Ocid, &tmp.path().join("nothing"), None, Quirks::Official).is_err());
}

fn coco_case() -> PathBuf {
    metrics_dir().join("coco/c01")
}

#[test]
fn coco_duplicate_ids_and_bad_rle() {
    let tmp = tempfile::tempdir().unwrap();
    let mut gt: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(coco_case().join("gt.json")).unwrap()).unwrap();
    let first_id = gt["annotations"][0]["id"].clone();
    gt["annotations"][1]["id"] = first_id;
    let p = tmp.path().join("gt.json");
    std::fs::write(&p, gt.to_string()).unwrap();
    let e = format!("{:#}", CocoGt::from_file(&p, "segmentation", CocoApi::Stock, &|_| true).expect_err("duplicate"));
    println!("{e}");
    assert!(e.contains("duplicate annotation id") && e.contains(&p.display().to_string()));

    let mut gt: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(coco_case().join("gt.json")).unwrap()).unwrap();
    gt["annotations"][2]["segmentation"]["counts"] = serde_json::json!("\u{7f}\u{7f}");
    std::fs::write(&p, gt.to_string()).unwrap();
    let e = format!("{:#}", CocoGt::from_file(&p, "segmentation", CocoApi::Stock, &|_| true).expect_err("bad rle"));
    println!("{e}");
    assert!(e.contains("annotations[2].segmentation") && e.contains("bad RLE counts"));

    let good = CocoGt::from_file(&coco_case().join("gt.json"), "segmentation", CocoApi::Stock, &|_| true).unwrap();
    let mut dets: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(coco_case().join("dets.json")).unwrap()).unwrap();
    dets[3]["segmentation"]["size"] = serde_json::json!([10, 10]);
    let d = tmp.path().join("dets.json");
    std::fs::write(&d, dets.to_string()).unwrap();
    let e = format!("{:#}", read_results(&d).expect_err("bad size"));
    println!("{e}");
    assert!(e.contains("result [3]") && e.contains(&d.display().to_string()));
    let mut dets: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(coco_case().join("dets.json")).unwrap()).unwrap();
    dets[0]["image_id"] = serde_json::json!(999);
    std::fs::write(&d, dets.to_string()).unwrap();
    let e = format!("{:#}", load_results(&good, read_results(&d).unwrap(), CocoApi::Stock).expect_err("unknown image"));
    assert!(e.contains("image id 999"));
}

#[test]
fn wisdom_requires_visible_and_occluded_masks() {
    let tmp = tempfile::tempdir().unwrap();
    let mut gt: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(coco_case().join("gt.json")).unwrap()).unwrap();
    for a in gt["annotations"].as_array_mut().unwrap() {
        let s = a["segmentation"].clone();
        a["visible_mask"] = s.clone();
        a["occluded_mask"] = s;
        a["occluded_rate"] = serde_json::json!(0.5);
    }
    gt["annotations"][4].as_object_mut().unwrap().remove("occluded_mask");
    let p = tmp.path().join("anns.json");
    std::fs::write(&p, gt.to_string()).unwrap();
    let e = format!("{:#}", Dataset::open(DatasetKind::Wisdom, tmp.path(), Some(&p), Quirks::Official).expect_err("missing mask"));
    println!("{e}");
    assert!(e.contains("annotations[4]") && e.contains("occluded_mask") && e.contains(&p.display().to_string()));
}

fn uoais(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_uoais")).args(args).output().unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(!text.contains("panicked"), "{text}");
    (out.status.success(), text)
}

#[test]
fn commands_report_errors_and_results() {
    let tmp = tempfile::tempdir().unwrap();
    let (root, preds) = osd_folder(tmp.path());
    let r = root.to_str().unwrap();
    let (ok, text) = uoais(&["eval", "--dataset", "osd", "--root", r, "--weights", "model.pth"]);
    assert!(!ok && text.contains("weights file model.pth does not exist"), "{text}");
    let out = tmp.path().join("report.json");
    let (ok, text) = uoais(&["eval", "--dataset", "osd", "--root", r, "--predictions", preds.to_str().unwrap(), "--out", out.to_str().unwrap(), "--no-progress"]);
    assert!(ok, "{text}");
    assert!(text.contains("Visible Metrics for OSD") && text.contains("Occlusion Classification on OSD"));
    let rep: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(rep["num_images"], 3);
    let (ok, text) = uoais(&["eval", "--dataset", "osd", "--root", tmp.path().join("none").to_str().unwrap(), "--predictions", "x"]);
    assert!(!ok && text.contains("not an OSD folder"), "{text}");
    // eval-coco
    let c = coco_case();
    let cout = tmp.path().join("coco.json");
    let (ok, text) = uoais(&["eval-coco", "--gt", c.join("gt.json").to_str().unwrap(), "--dt", c.join("dets.json").to_str().unwrap(), "--out", cout.to_str().unwrap()]);
    assert!(ok && text.contains("AP 0.1127"), "{text}");
    let got: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&cout).unwrap()).unwrap();
    let want: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(c.join("expected.json")).unwrap()).unwrap();
    assert_eq!(got["AP"], want["AP"]);
    let (ok, text) = uoais(&["eval-coco", "--gt", c.join("missing.json").to_str().unwrap(), "--dt", c.join("dets.json").to_str().unwrap()]);
    assert!(!ok && text.contains("missing.json"), "{text}");
    // eval-cases on the extra/ folder: checks against expected.json
    let eout = tmp.path().join("cases_out");
    let (ok, text) = uoais(&["eval-cases", metrics_dir().join("extra").to_str().unwrap(), "--out", eout.to_str().unwrap()]);
    assert!(ok && !text.contains("MISMATCH"), "{text}");
    assert!(eout.join("extra/e04.json").is_file() && eout.join("extra/dataset.json").is_file());
}
