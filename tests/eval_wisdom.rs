//! `uoais eval --dataset wisdom --predictions`: a WISDOM-style annotation file and per-image
//! prediction files built from each golden `coco/` case give pycocotools' numbers for the
//! amodal mask task (stock API = `--quirks corrected`).

use uoais_dev::fixture::metrics_dir;
use serde_json::{json, Value};
use std::path::PathBuf;
use uoais::eval::dataset::{evaluate_dataset, saved_predictions, Dataset, DatasetKind, EvalOptions};
use uoais::output::predictions::{ImagePredictions, InstancePrediction};
use uoais::eval::Quirks;
use uoais::structures::rle::RleJson;

fn coco_dir() -> PathBuf {
    metrics_dir().join("coco")
}

fn read(p: &std::path::Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn wisdom_amodal_segm_equals_pycocotools() {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(coco_dir()).unwrap().map(|e| e.unwrap().path()).filter(|p| p.join("gt.json").is_file()).collect();
    dirs.sort();
    for dir in dirs {
        let tmp = tempfile::tempdir().unwrap();
        let mut gt = read(&dir.join("gt.json"));
        for a in gt["annotations"].as_array_mut().unwrap() {
            a["visible_mask"] = a["segmentation"].clone();
            a["occluded_mask"] = a["segmentation"].clone();
            a["occluded_rate"] = json!(0.3);
        }
        let ann = tmp.path().join("anns.json");
        std::fs::write(&ann, gt.to_string()).unwrap();
        let dets = read(&dir.join("dets.json"));
        let preds = tmp.path().join("preds");
        for im in gt["images"].as_array().unwrap() {
            let id = im["id"].as_i64().unwrap();
            let instances: Vec<InstancePrediction> = dets
                .as_array()
                .unwrap()
                .iter()
                .filter(|d| d["image_id"].as_i64() == Some(id))
                .map(|d| {
                    let m: RleJson = serde_json::from_value(d["segmentation"].clone()).unwrap();
                    InstancePrediction { bbox: [0.0, 0.0, 1.0, 1.0], score: d["score"].as_f64().unwrap(), occluded: true, occlusion_score: None, visible_mask: m.clone(), amodal_mask: m.clone(), invisible_mask: Some(m) }
                })
                .collect();
            let name = im["file_name"].as_str().unwrap();
            let key = name.trim_end_matches(".png");
            let p = ImagePredictions { image: name.into(), height: im["height"].as_u64().unwrap() as usize, width: im["width"].as_u64().unwrap() as usize, instances, foreground: None, occlusion_graph: None, geometry: None, source: None };
            p.write(&preds.join(format!("{key}.json"))).unwrap();
        }
        let expected = read(&dir.join("expected.json"));
        for quirks in [Quirks::Corrected, Quirks::Official] {
            let ds = Dataset::open(DatasetKind::Wisdom, tmp.path(), Some(&ann), quirks).unwrap();
            let mut p = saved_predictions(&preds);
            let report = evaluate_dataset(&ds, &mut p, &EvalOptions { quirks, score_thresh: None, progress: false }).unwrap();
            let j = report.to_json(quirks);
            println!("{} {quirks:?}\n{}", dir.display(), report.tables());
            if quirks == Quirks::Corrected {
                for task in ["amodal_segm", "visible_segm", "occlusion_segm"] {
                    assert_eq!(j["tasks"][task]["stats_list"], expected["stats_list"], "{} {task}", dir.display());
                }
            } else {
                let ap = j["tasks"]["amodal_segm"]["AP"].as_f64().unwrap();
                assert!((0.0..=1.0).contains(&ap));
            }
        }
    }
}
