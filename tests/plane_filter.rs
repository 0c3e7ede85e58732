//! Issue 12 §4: the RANSAC table-plane filter (spec §13) on synthetic table scenes whose plane is
//! known exactly (the table top z = 0 in the world, seen through the scene's camera): the fitted
//! plane within 5 mm and 2° on 20 scenes with sensor noise, every tabletop object kept, an
//! "instance" lying on the table dropped; and the per-instance 3-D centroids against the scene.

mod common;

use uoais::scene::plane::{angle_deg, filter_plane_instances, fit_table_plane, PlaneOptions};
use uoais::scene::{instance_geometry, Intrinsics};
use uoais::structures::{AmodalInstances, BitMask};
use uoais::synth::math::Vec3;
use uoais::synth::{generate, image_seed, SceneChoice, SynthConfig};

fn instances(s: &uoais::synth::SynthSample) -> AmodalInstances {
    let (w, h) = (s.render.width, s.render.height);
    let mut inst = AmodalInstances::empty((h, w));
    for a in &s.instances {
        let v = BitMask::from_bytes(&a.visible, h, w).unwrap();
        let am = BitMask::from_bytes(&a.amodal, h, w).unwrap();
        inst.boxes.push([0.0; 4]);
        inst.scores.push(1.0);
        inst.classes.push(0);
        inst.occluded.push(false);
        inst.occlusion_scores.push(1.0);
        inst.invisible_masks.push(am.and_not(&v).unwrap());
        inst.visible_masks.push(v);
        inst.amodal_masks.push(am);
    }
    inst
}

#[test]
fn fitted_table_plane_is_within_5_mm_and_2_degrees_on_20_scenes() {
    let cfg = SynthConfig { scene: SceneChoice::Table, min_objects: 3, max_objects: 12, ..SynthConfig::default() };
    let (mut worst_mm, mut worst_deg) = (0.0f64, 0.0f64);
    let (mut kept, mut objects) = (0, 0);
    for i in 0..20 {
        let s = generate(&cfg, image_seed(12, "plane", i));
        let ki = &s.camera.intrinsics;
        let k = Intrinsics { fx: ki.fx, fy: ki.fy, cx: ki.cx, cy: ki.cy };
        let (w, h) = (s.render.width, s.render.height);
        // The true plane in the camera frame: the world's z = 0 through the camera pose.
        let pose = &s.camera.world_to_camera;
        let n = pose.apply_dir(Vec3 { x: 0.0, y: 0.0, z: 1.0 });
        let p0 = pose.apply(Vec3 { x: 0.0, y: 0.0, z: 0.0 });
        let (mut n, mut d) = ([n.x, n.y, n.z], -(n.x * p0.x + n.y * p0.y + n.z * p0.z));
        if d < 0.0 {
            n = n.map(|v| -v);
            d = -d;
        }
        let depth_mm: Vec<f32> = s.depth.iter().map(|&z| z * 1000.0).collect();
        let opts = PlaneOptions { seed: i, ..PlaneOptions::default() };
        let (plane, on) = fit_table_plane(&depth_mm, h, w, &k, &opts).expect("a plane");
        let (err_mm, err_deg) = ((plane.d - d).abs() * 1000.0, angle_deg(plane.normal, n));
        worst_mm = worst_mm.max(err_mm);
        worst_deg = worst_deg.max(err_deg);
        assert!(err_mm < 5.0 && err_deg < 2.0, "scene {i}: {err_mm:.2} mm, {err_deg:.2} deg ({plane:?} vs {n:?} {d})");
        assert_eq!(fit_table_plane(&depth_mm, h, w, &k, &opts).unwrap().0, plane, "seeded: repeats");

        // Objects stand on the table: kept. A patch of bare table as an instance: dropped.
        let mut inst = instances(&s);
        let n_obj = inst.len();
        let mut patch = BitMask::new(h, w);
        let free: Vec<(usize, usize)> = on.ones().filter(|&(y, x)| s.render.ids[y * w + x] == uoais::synth::render::ID_SUPPORT).take(400).collect();
        for &(y, x) in &free {
            patch.set(y, x, true);
        }
        inst.boxes.push([0.0; 4]);
        inst.scores.push(1.0);
        inst.classes.push(0);
        inst.occluded.push(false);
        inst.occlusion_scores.push(1.0);
        inst.visible_masks.push(patch.clone());
        inst.amodal_masks.push(patch.clone());
        inst.invisible_masks.push(BitMask::new(h, w));
        let removed = filter_plane_instances(&mut inst, &on, &opts);
        assert!(removed >= 1 && inst.len() < n_obj + 1, "scene {i}: the table patch is dropped");
        kept += inst.len();
        objects += n_obj;

        // 3-D centroids: at the objects' depth, in front of the plane.
        let geo = instance_geometry(&instances(&s), Some(&depth_mm), Some(&k));
        for g in geo.iter().filter(|g| g.points > 50) {
            let c = g.centroid_m.unwrap();
            assert!(plane.distance(c) > 0.0, "scene {i}: centroid {c:?} above the table");
        }
    }
    println!("worst plane error over 20 scenes: {worst_mm:.2} mm, {worst_deg:.3} deg; {kept} of {objects} tabletop objects kept");
    assert_eq!(kept, objects, "every tabletop object is kept");
}

/// `eval --plane-filter` (issue 12 §4): the same model's predictions with the filter are the
/// unfiltered ones minus those lying on the table, and the report records the filter.
#[test]
fn eval_with_the_plane_filter_drops_only_instances() {
    use std::process::Command;
    let run = |args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_uoais")).args(args).output().unwrap();
        assert!(o.status.success(), "uoais {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    };
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("osd");
    let r = root.to_str().unwrap();
    run(&["synth", "--out", r, "--layout", "osd", "--scene", "table", "--num", "3", "--seed", "8", "--objects", "4..8", "--width", "320", "--height", "240", "--threads", "2"]);
    // The synthetic camera: fx = fy = 615 · 320 / 640, principal point at the centre.
    let k = "307.5,307.5,160,120";
    let count = |dir: &std::path::Path| -> Vec<(String, Vec<[f64; 4]>)> {
        let mut files: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
        files.sort();
        files
            .iter()
            .map(|p| {
                let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
                let boxes = v["instances"].as_array().unwrap().iter().map(|i| serde_json::from_value(i["box"].clone()).unwrap()).collect();
                (p.file_name().unwrap().to_string_lossy().into_owned(), boxes)
            })
            .collect()
    };
    let (plain, filtered) = (tmp.path().join("plain"), tmp.path().join("filtered"));
    let common = ["eval", "--dataset", "osd", "--root", r, "--score-thresh", "0.05", "--threads", "2", "--no-progress"];
    let report = tmp.path().join("r.json");
    let mut a: Vec<&str> = common.to_vec();
    a.extend(["--save-predictions", plain.to_str().unwrap(), "--out", report.to_str().unwrap()]);
    run(&a);
    let mut b: Vec<&str> = common.to_vec();
    b.extend(["--save-predictions", filtered.to_str().unwrap(), "--intrinsics", k, "--plane-filter", "--out", report.to_str().unwrap()]);
    run(&b);
    let (p, f) = (count(&plain), count(&filtered));
    assert_eq!(p.len(), f.len());
    let (mut kept, mut all) = (0, 0);
    for ((name, pb), (_, fb)) in p.iter().zip(&f) {
        assert!(fb.iter().all(|b| pb.contains(b)), "{name}: the filter only removes instances");
        kept += fb.len();
        all += pb.len();
    }
    println!("plane filter kept {kept} of {all} predictions");
    assert!(kept < all, "at score 0.05 some detections lie on the table and are dropped");
    common::schema::assert_valid_report(&report);
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(v["model"]["plane_filter"]["intrinsics"], k);
}
