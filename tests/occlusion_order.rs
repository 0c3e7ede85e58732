//! Issue 12: the occlusion graph, retrieval plans and their evaluation against the exact
//! occlusion relations of synthetic scenes. Ground-truth masks given as predictions must give
//! 100 % order accuracy and plan correctness (both layouts, table and bin); perturbed masks
//! degrade gracefully; `uoais plan` and `uoais eval-order` work end to end.

mod common;

use std::path::Path;
use std::process::Command;
use uoais::eval::order::{evaluate_order, ground_truth_predictions, load_ground_truth, OrderOptions, OrderPredictions, Perturbation};
use uoais::scene::truth::OcclusionTruth;
use uoais::synth::{write_dataset, DatasetOptions, Layout, SceneChoice, SynthConfig};

fn synth(out: &Path, layout: Layout, scene: SceneChoice, num: u64, seed: u64) {
    let o = DatasetOptions {
        out: out.to_path_buf(),
        num,
        seed,
        split: "val".into(),
        layout,
        config: SynthConfig { width: 320, height: 240, scene, min_objects: 4, max_objects: 14, ..SynthConfig::default() },
        threads: None,
        preview: 0,
        progress: false,
    };
    write_dataset(&o).unwrap();
}

fn opts() -> OrderOptions {
    OrderOptions { split: "val".into(), ..OrderOptions::default() }
}

fn gt(perturb: Perturbation) -> OrderPredictions {
    OrderPredictions::GroundTruth { perturb, seed: 7 }
}

#[test]
fn ground_truth_masks_give_perfect_order_and_plans_on_table_and_bin() {
    for (scene, seed) in [(SceneChoice::Table, 3), (SceneChoice::Bin, 4)] {
        let dir = tempfile::tempdir().unwrap();
        synth(dir.path(), Layout::Osd, scene, 8, seed);
        let r = evaluate_order(dir.path(), &gt(Perturbation::None), &opts()).unwrap();
        let (c, m) = (&r.counts, &r.metrics);
        println!("{scene:?}: {c:?}\n{m:?}");
        assert!(c.gt_pairs >= 5 && c.occluded_targets >= 5, "too few occlusions to test: {c:?}");
        assert_eq!(c.matched, c.gt_instances);
        assert_eq!(m.order_accuracy, Some(1.0), "{scene:?}");
        assert_eq!(m.order_accuracy_all, Some(1.0));
        assert_eq!((m.edge_precision, m.edge_recall), (Some(1.0), Some(1.0)), "{c:?}");
        assert_eq!(m.graph_plan_correct, Some(1.0));
        assert_eq!(m.paper_plan_sufficient, Some(1.0));
        assert_eq!(m.unoccluded_empty_plan, Some(1.0));
    }
}

#[test]
fn uoais_sim_layout_relations_are_exact_and_score_perfectly() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path(), Layout::UoaisSim, SceneChoice::Mixed, 6, 5);
    let (layout, images) = load_ground_truth(dir.path(), &opts()).unwrap();
    assert_eq!(layout, "uoais-sim");
    // Every relation is exactly |visible(A) ∧ invisible(B)| of the annotation masks, behind.
    let mut relations = 0;
    for g in &images {
        let t: &OcclusionTruth = &g.truth;
        assert_eq!(t.instances.len(), g.visible.len());
        for r in &t.relations {
            let inv = g.amodal[r.occludee].and_not(&g.visible[r.occludee]).unwrap();
            assert_eq!(r.pixels, g.visible[r.occluder].and_count(&inv), "{} {:?}", g.key, r);
            assert!(r.depth_gap_m > 0.0, "an occluder lies in front: {r:?}");
            relations += 1;
        }
        for (i, ti) in t.instances.iter().enumerate() {
            let from_relations: u64 = t.relations.iter().filter(|r| r.occludee == i).map(|r| r.pixels).sum();
            assert_eq!(from_relations + ti.hidden_by_support + ti.hidden_by_unlisted, ti.invisible_pixels, "every hidden pixel is accounted for");
        }
    }
    assert!(relations > 0);
    let r = evaluate_order(dir.path(), &gt(Perturbation::None), &opts()).unwrap();
    assert_eq!(r.metrics.order_accuracy, Some(1.0));
    assert_eq!(r.metrics.graph_plan_correct, Some(1.0));
}

#[test]
fn perturbed_masks_degrade_gracefully() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path(), Layout::Osd, SceneChoice::Mixed, 10, 9);
    let mut rows = Vec::new();
    for p in ["none", "erode:1", "erode:2", "dilate:2", "amodal-dilate:2", "amodal-dilate:6", "drop:0.2"] {
        let r = evaluate_order(dir.path(), &gt(p.parse().unwrap()), &opts()).unwrap();
        println!("{p:>16}: {:?}", r.metrics);
        rows.push((p, r.metrics));
    }
    let get = |p: &str| rows.iter().find(|(k, _)| *k == p).unwrap().1.clone();
    assert_eq!(get("none").order_accuracy, Some(1.0));
    for p in ["erode:1", "dilate:2", "amodal-dilate:2"] {
        let m = get(p);
        assert!(m.order_accuracy.unwrap() >= 0.8, "{p}: {m:?}");
        assert!(m.edge_f.unwrap() >= 0.5, "{p}: {m:?}");
    }
    // Stronger erosion at this small size (320×240) loses thin visible slivers: fewer matches,
    // fewer edges found, never more than with a lighter erosion.
    assert!(get("erode:2").edge_recall.unwrap() <= get("erode:1").edge_recall.unwrap());
    // Blurrier amodal masks: more spurious edges, lower precision, never better than exact.
    assert!(get("amodal-dilate:6").edge_precision.unwrap() <= get("amodal-dilate:2").edge_precision.unwrap());
    assert!(get("amodal-dilate:6").edge_precision.unwrap() < 1.0);
    // Dropped instances: the surviving pairs are still ordered right, recall and plans suffer.
    let d = get("drop:0.2");
    assert_eq!(d.order_accuracy, Some(1.0), "{d:?}");
    assert!(d.order_accuracy_all.unwrap() < 1.0 && d.edge_recall.unwrap() < 1.0 && d.graph_plan_correct.unwrap() < 1.0, "{d:?}");
}

fn uoais(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_uoais")).args(args).output().unwrap()
}

#[test]
fn plan_and_eval_order_commands() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    synth(&root, Layout::Osd, SceneChoice::Table, 4, 21);
    let (_, images) = load_ground_truth(&root, &opts()).unwrap();
    // Predictions files from the ground truth, with their graph as `uoais infer` writes it.
    let preds = dir.path().join("preds");
    std::fs::create_dir_all(&preds).unwrap();
    let mut checked = (0, 0);
    for g in &images {
        let (mut p, _) = ground_truth_predictions(g, Perturbation::None, 0);
        let inst = uoais::output::to_instances(&p).unwrap();
        p.occlusion_graph = Some(uoais::build_graph(&inst, g.depth_mm.as_deref(), &uoais::GraphOptions::default()));
        let file = preds.join(format!("{}.json", g.key));
        p.write(&file).unwrap();
        common::schema::assert_valid_predictions(&file);
        let graph = p.occlusion_graph.as_ref().unwrap();
        let edges = g.truth.edges(&uoais::GraphOptions::default());
        for t in 0..inst.len() {
            let required = uoais::scene::graph::transitive_occluders(inst.len(), edges.iter().copied(), t);
            let out = dir.path().join(format!("plan_{}_{t}.json", g.key));
            let run = uoais(&["plan", "--predictions", file.to_str().unwrap(), "--target", &t.to_string(), "--out", out.to_str().unwrap()]);
            assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
            common::schema::assert_follows(&out, "plan");
            let plan: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
            let mut order: Vec<usize> = plan["steps"].as_array().unwrap().iter().map(|s| s["instance"].as_u64().unwrap() as usize).collect();
            // Leaves first: nothing removed later hides something removed earlier.
            for (k, &a) in order.iter().enumerate() {
                for &b in &order[k + 1..] {
                    assert!(!graph.dag_edges().any(|e| e.occluder == b && e.occludee == a), "{b} hides {a} but is removed later");
                }
            }
            order.sort_unstable();
            assert_eq!(order, required, "{} target {t}", g.key);
            assert!(out.with_extension("png").is_file());
            if required.is_empty() {
                checked.0 += 1;
            } else {
                checked.1 += 1;
            }
        }
    }
    assert!(checked.0 > 0 && checked.1 > 0, "{checked:?}");

    // A point outside every object is a clear error; a point on an object picks it.
    let file = preds.join(format!("{}.json", images[0].key));
    let out = dir.path().join("p.json");
    let miss = uoais(&["plan", "--predictions", file.to_str().unwrap(), "--target-point", "0,0", "--out", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&miss.stderr);
    assert!(!miss.status.success() && err.contains("outside every object"), "{err}");
    let (y, x) = images[0].visible[0].ones().next().unwrap();
    let hit = uoais(&["plan", "--predictions", file.to_str().unwrap(), "--target-point", &format!("{x},{y}"), "--rule", "paper", "--out", out.to_str().unwrap()]);
    assert!(hit.status.success(), "{}", String::from_utf8_lossy(&hit.stderr));
    let plan: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(plan["target"], 0);
    assert_eq!(plan["rule"], "paper");

    let report = dir.path().join("order.json");
    let run = uoais(&["eval-order", "--root", root.to_str().unwrap(), "--predictions", preds.to_str().unwrap(), "--out", report.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(stdout.contains("order accuracy"), "{stdout}");
    common::schema::assert_follows(&report, "order_report");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["metrics"]["order_accuracy"], 1.0);
    assert_eq!(r["metrics"]["graph_plan_correct"], 1.0);
    let run = uoais(&["eval-order", "--root", root.to_str().unwrap(), "--from-ground-truth", "--perturb", "erode:1"]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
}
