//! `Quirks::Corrected` fixes exactly the official bugs documented in `uoais::eval::quirks`,
//! and leaves every number unchanged where no bug is involved.

use uoais_dev::fixture::metrics_dir;
use uoais_dev::metric_cases::cases::{read_case, score_case, Case};
use uoais::eval::Quirks;

fn case(name: &str) -> Case {
    let root = metrics_dir();
    let sub = if name.starts_with('e') { "extra" } else { "cases" };
    read_case(&root.join(sub).join(name)).unwrap()
}

#[test]
fn corrected_amodal_pairs_each_label_with_its_own_layer() {
    let c = case("e04");
    let official = score_case(&c, Quirks::Official).amodal.unwrap();
    let corrected = score_case(&c, Quirks::Corrected).amodal.unwrap();
    // The same case without its empty predicted amodal mask: no misalignment can occur, so the
    // official code is right there, and the corrected mode must agree with it.
    let mut trimmed = c.clone();
    let empty = trimmed.pred.instances.iter().position(|p| p.amodal.is_empty()).expect("e04 has an empty amodal mask");
    trimmed.pred.instances.remove(empty);
    let reference = score_case(&trimmed, Quirks::Official).amodal.unwrap();
    let (a, b) = (corrected.amodal.metrics.values(), reference.amodal.metrics.values());
    println!("official {:?}\ncorrected {:?}", official.amodal.metrics.values(), a);
    assert_eq!(a, b);
    assert!(corrected.amodal.metrics.objects_p > official.amodal.metrics.objects_p);
}

#[test]
fn corrected_boundary_without_boundary_pixels_is_zero() {
    let e02 = score_case(&case("e02"), Quirks::Official);
    assert!(e02.visible.metrics.boundary_p.is_nan());
    let c02 = score_case(&case("e02"), Quirks::Corrected);
    assert_eq!(c02.visible.metrics.boundary_p, 0.0);
    let c03 = score_case(&case("e03"), Quirks::Corrected);
    assert_eq!(c03.visible.metrics.boundary_r, 0.0);
    assert_eq!(c03.visible.metrics.objects_p, score_case(&case("e03"), Quirks::Official).visible.metrics.objects_p);
}

#[test]
fn corrected_scores_images_without_amodal_gt() {
    let c = case("e00");
    assert!(score_case(&c, Quirks::Official).amodal.is_err());
    let r = score_case(&c, Quirks::Corrected).amodal.expect("corrected mode scores it");
    assert_eq!((r.amodal.metrics.objects_p, r.amodal.metrics.objects_r), (0.0, 1.0));
    assert_eq!(r.counts.num_inst_all_gt, 0);
}

#[test]
fn corrected_invisible_region_excludes_visible_pixels_outside_amodal() {
    let c = case("020");
    let o = score_case(&c, Quirks::Official).amodal.unwrap().intermediates;
    let k = score_case(&c, Quirks::Corrected).amodal.unwrap().intermediates;
    println!("all_occ_pred official {} corrected {}", o.all_occ_pred, k.all_occ_pred);
    assert!(k.all_occ_pred < o.all_occ_pred);
}

#[test]
fn corrected_occlusion_miou_is_symmetric() {
    // case 013: GT-occluded objects, no prediction classified occluded. Officially the union
    // holds the predicted XOR area of every pair and no GT area; corrected, it holds the GT
    // invisible area and no predicted area.
    let c = case("013");
    let o = score_case(&c, Quirks::Official).amodal.unwrap();
    let k = score_case(&c, Quirks::Corrected).amodal.unwrap();
    assert_eq!(k.intermediates.assign_occ_pred, 0);
    assert!(k.intermediates.assign_occ_gt > 0 && o.intermediates.assign_occ_gt == 0);
    assert_eq!(k.occlusion.occ_ious, 0.0);
}

#[test]
fn corrected_equals_official_where_no_bug_is_involved() {
    for name in ["000", "001", "016", "022", "024"] {
        let c = case(name);
        let (o, k) = (score_case(&c, Quirks::Official), score_case(&c, Quirks::Corrected));
        assert_eq!(o.visible.metrics.values(), k.visible.metrics.values(), "{name}");
        let (oa, ka) = (o.amodal.unwrap(), k.amodal.unwrap());
        assert_eq!(oa.amodal.metrics.values(), ka.amodal.metrics.values(), "{name}");
        assert_eq!(oa.counts, ka.counts, "{name}");
    }
}
