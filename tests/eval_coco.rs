//! COCO mask AP/AR equal pycocotools' COCOeval on the golden `coco/` cases, and our RLE
//! encoder reproduces pycocotools' counts strings.

use uoais_dev::fixture::metrics_dir;
use std::path::PathBuf;
use uoais::data::coco::{load_results, read_results};
use uoais::eval::coco::{evaluate, CocoApi, CocoGt, CocoStats, IouType};
use uoais::structures::rle::{Rle, RleJson};

fn coco_dir() -> PathBuf {
    metrics_dir().join("coco")
}

fn cases() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(coco_dir()).unwrap().map(|e| e.unwrap().path()).filter(|p| p.join("gt.json").is_file()).collect();
    v.sort();
    assert!(!v.is_empty());
    v
}

#[test]
fn coco_stats_match_pycocotools() {
    for dir in cases() {
        let gt = CocoGt::from_file(&dir.join("gt.json"), "segmentation", CocoApi::Stock, &|_| true).unwrap();
        let dets = load_results(&gt, read_results(&dir.join("dets.json")).unwrap(), CocoApi::Stock).unwrap();
        let stats = evaluate(&gt, &dets, IouType::Segm, CocoApi::Stock);
        let expected: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap()).unwrap();
        let mut max_rel = 0.0f64;
        for (k, name) in CocoStats::NAMES.iter().enumerate() {
            let want = expected["stats"][name].as_f64().unwrap();
            let got = stats.0[k];
            let rel = if want == got { 0.0 } else { (want - got).abs() / want.abs().max(got.abs()) };
            max_rel = max_rel.max(rel);
            assert!(rel <= 1e-12, "{}: {name} expected {want} got {got}", dir.display());
        }
        for (key, got) in [("AP", stats.ap()), ("AP50", stats.ap50()), ("AP75", stats.ap75()), ("AR@100", stats.ar100())] {
            assert_eq!(expected[key].as_f64().unwrap(), got, "{}: {key}", dir.display());
        }
        let lines = stats.summary_lines();
        let want_lines: Vec<String> = expected["summarize_text"].as_array().unwrap().iter().map(|v| v.as_str().unwrap().trim().to_string()).collect();
        assert_eq!(lines.iter().map(|l| l.trim().to_string()).collect::<Vec<_>>(), want_lines, "{}", dir.display());
        println!("{}: AP {:.4} AP50 {:.4} AP75 {:.4} AR100 {:.4}, max rel diff {max_rel:.1e}", dir.display(), stats.ap(), stats.ap50(), stats.ap75(), stats.ar100());
    }
}

fn all_rles(v: &serde_json::Value, out: &mut Vec<RleJson>) {
    match v {
        serde_json::Value::Object(m) => {
            if let (Some(size), Some(serde_json::Value::String(c))) = (m.get("size"), m.get("counts")) {
                out.push(RleJson { size: [size[0].as_u64().unwrap() as usize, size[1].as_u64().unwrap() as usize], counts: c.clone() });
            }
            m.values().for_each(|x| all_rles(x, out));
        }
        serde_json::Value::Array(a) => a.iter().for_each(|x| all_rles(x, out)),
        _ => {}
    }
}

#[test]
fn rle_round_trip_matches_pycocotools_strings() {
    let mut n = 0;
    for dir in cases() {
        for f in ["gt.json", "dets.json"] {
            let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join(f)).unwrap()).unwrap();
            let mut rles = Vec::new();
            all_rles(&v, &mut rles);
            for j in rles {
                let rle = Rle::from_json(&j).unwrap();
                let pixels = rle.decode().unwrap();
                let again = Rle::encode(&pixels, j.size[0], j.size[1]).unwrap();
                assert_eq!(again.to_json(), j, "{}/{f}", dir.display());
                assert_eq!(again.decode().unwrap(), pixels);
                assert_eq!(again.area(), pixels.iter().map(|&p| p as u64).sum::<u64>());
                n += 1;
            }
        }
    }
    println!("{n} RLE strings re-encoded identically");
    assert!(n > 100);
}
