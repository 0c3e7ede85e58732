//! Issue 12 §5: the RGB-only network and the paper's Amodal Mask R-CNN, ORCNN and ASN-like
//! baselines as presets. Each (at the fixtures' reduced widths) trains a few iterations on
//! synthetic scenes, saves, loads and infers through the CLI. Amodal Mask R-CNN and ORCNN have
//! no occlusion head (no `loss_occ_cls`) and decide occlusion by the visible/amodal area ratio;
//! ORCNN adds the occlusion-mask loss of CROSS_CHECK; ASN classifies occlusion per proposal at
//! box level and feeds concat[G1, G1_occ] to the multi-level-coding branch.

mod common;
use common::cli::{s, uoais};
use common::schema::assert_valid_predictions;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use uoais::config::presets;
use uoais::modeling::uoais_net::UoaisNet;
use uoais::output::predictions::ImagePredictions;
use uoais::util::trace::Trace;

#[test]
fn presets_train_save_load_and_infer() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("sim");
    let o = uoais(&["synth", "--out", s(&data), "--num", "4", "--seed", "3", "--objects", "3..6", "--width", "160", "--height", "128", "--threads", "2"]);
    assert!(o.status.success());
    let rgb = data.join("train/tabletop/color/000000.png");
    let rgb = if rgb.is_file() { rgb } else { data.join("train/bin/color/000000.png") };
    // UOAIS-Sim depth is in 0.1 mm.
    let depth = rgb.parent().unwrap().parent().unwrap().join("depth").join(rgb.file_name().unwrap());
    for preset in ["tiny_rgb", "tiny_amodal_mrcnn", "tiny_orcnn", "tiny_asn"] {
        let out = tmp.path().join(preset);
        let o = uoais(&["train", "--config", preset, "--data", s(&data), "--out", s(&out), "--iters", "2", "--threads", "2", "--workers", "1", "--quiet"]);
        assert!(o.status.success(), "{preset}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(common::schema::assert_rows_follow(&out.join("metrics.jsonl"), "train_metrics") > 0);
        let metrics = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
        let has_occ_loss = metrics.contains("loss_occ_cls");
        assert_eq!(has_occ_loss, preset == "tiny_rgb" || preset == "tiny_asn", "{preset}: occlusion loss only with an occlusion head");
        assert_eq!(metrics.contains("loss_occlusion_mask"), preset == "tiny_orcnn", "{preset}: CROSS_CHECK's loss");
        let weights = out.join("model_final.safetensors");
        assert!(weights.is_file(), "{preset}: no model_final.safetensors");
        let res = tmp.path().join(format!("{preset}_out"));
        let o = uoais(&["infer", "--config", preset, "--weights", s(&weights), "--rgb", s(&rgb), "--depth", s(&depth), "--out", s(&res), "--score-thresh", "0", "--threads", "2", "--depth-unit", "0.1mm"]);
        assert!(o.status.success(), "{preset}: {}", String::from_utf8_lossy(&o.stderr));
        let json = res.join(format!("{}.json", rgb.file_stem().unwrap().to_str().unwrap()));
        assert_valid_predictions(&json);
        let p = ImagePredictions::read(&json).unwrap();
        assert!(!p.instances.is_empty(), "{preset}: score 0 keeps the detections");
        if preset == "tiny_asn" {
            check_asn_weights_and_occlusion(&weights);
        } else if preset != "tiny_rgb" {
            let inst = uoais::output::to_instances(&p).unwrap();
            for i in 0..inst.len() {
                let (v, a) = (inst.visible_masks[i].count() as f64, inst.amodal_masks[i].count() as f64);
                assert_eq!(inst.occluded[i], !(v / a > 0.95), "instance {i}: occluded by the area ratio {v}/{a}");
            }
        }
    }
    // The presets are what their switches say.
    let b = presets::amodal_mrcnn();
    assert!(!b.hom.hierarchical && !b.hom.multi_level_coding && !b.hom.occ_cls_at_mask);
    assert!(presets::orcnn().hom.cross_check && !b.hom.cross_check);
    let a = presets::asn();
    assert!(a.hom.occ_cls_at_box && a.hom.multi_level_coding && !a.hom.hierarchical && !a.hom.occ_cls_at_mask);
    let r = presets::rgb();
    assert!(!r.input.depth && r.input.pixel_mean == [103.530, 116.280, 123.675]);
}

/// The ASN state dict has the official module names and shapes, and each detection's occlusion
/// comes from the box-level classifier at its own proposal's row.
fn check_asn_weights_and_occlusion(weights: &std::path::Path) {
    let sd = uoais::checkpoint::load_state_dict(weights).unwrap();
    let cfg = presets::by_name("tiny_asn").unwrap();
    let c = cfg.backbone.fpn_out_channels;
    for k in 1..=cfg.box_head.num_conv {
        assert!(sd.contains_key(&format!("roi_heads.occ_cls_box_head.conv{k}.weight")), "occ_cls_box_head.conv{k}");
    }
    let flat = cfg.box_head.conv_dim * cfg.box_head.pooler_resolution.pow(2);
    assert_eq!(sd["roi_heads.occ_cls_box_predictor.cls_score.weight"].dims(), &[2, flat]);
    assert_eq!(sd["roi_heads.occ_cls_box_predictor.bbox_pred.weight"].dims(), &[4, flat]);
    // ConvTranspose2d weights are (in, out, k, k): F_B reads concat[G1, G1_occ].
    assert_eq!(sd["roi_heads.extraction_mlc_layer0.weight"].dims(), &[2 * c, c, 2, 2]);
    assert!(!sd.keys().any(|k| k.starts_with("roi_heads.occ_cls_mask_head.")), "no mask-level occlusion head");

    let net = UoaisNet::load(&cfg, VarBuilder::from_tensors(sd.into_iter().collect(), DType::F32, &Device::Cpu)).unwrap();
    let channels = cfg.input.pixel_mean.len();
    let x = Tensor::randn(0f32, 1.0, (1, channels, 128, 160), &Device::Cpu).unwrap();
    let mut trace = Trace::on();
    let out = net.forward(&x, (128, 160), &mut trace).unwrap();
    let det = &out.detections;
    assert!(!det.boxes.is_empty(), "score threshold 0 keeps detections");
    let logits = trace.get("box.occlusion_logits").expect("box-level occlusion logits").to_vec2::<f32>().unwrap();
    let rows: Vec<i64> = trace.get("det.proposal_index").unwrap().to_vec1::<i64>().unwrap();
    let probs = det.occlusion_probs.as_ref().expect("ASN gives occlusion probabilities");
    assert_eq!(probs.len(), rows.len());
    for (p, &r) in probs.iter().zip(&rows) {
        let l = &logits[r as usize];
        let m = l[0].max(l[1]);
        let (e0, e1) = ((l[0] - m).exp(), (l[1] - m).exp());
        let want = [e0 / (e0 + e1), e1 / (e0 + e1)];
        assert!((p[0] - want[0]).abs() < 1e-6 && (p[1] - want[1]).abs() < 1e-6, "proposal {r}: {p:?} vs softmax {want:?}");
    }
}

/// `train --precision fast` (issue 13 §3): the same run with f32 training sums: it trains, and
/// its losses are close to, but not bit-identical with, the reference precision's.
#[test]
fn fast_precision_trains_close_to_the_reference() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("sim");
    assert!(uoais(&["synth", "--out", s(&data), "--num", "2", "--seed", "4", "--objects", "3..5", "--width", "160", "--height", "128", "--threads", "2"]).status.success());
    let losses = |precision: &str| -> Vec<f64> {
        let out = tmp.path().join(precision);
        let o = uoais(&["train", "--config", "tiny_depth", "--data", s(&data), "--out", s(&out), "--iters", "1", "--threads", "2", "--workers", "1", "--quiet", "--precision", precision]);
        assert!(o.status.success(), "{precision}: {}", String::from_utf8_lossy(&o.stderr));
        let first = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
        let row: serde_json::Value = serde_json::from_str(first.lines().next().unwrap()).unwrap();
        row["losses"].as_array().unwrap().iter().map(|p| p[1].as_f64().unwrap()).collect()
    };
    let (reference, fast) = (losses("reference"), losses("fast"));
    assert_eq!(reference.len(), fast.len());
    assert_ne!(reference, fast, "the precision changes the sums");
    for (r, f) in reference.iter().zip(&fast) {
        assert!((r - f).abs() <= 1e-3 * r.abs().max(1.0), "loss {r} vs {f}");
    }
}
