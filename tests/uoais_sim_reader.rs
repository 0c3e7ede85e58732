//! `data::uoais_sim`: reads the official-format example dataset, rasterises polygons exactly like
//! pycocotools, accepts uncompressed RLE, and rejects malformed input with clear errors.

use std::path::Path;
use uoais::data::uoais_sim::polygon::{mask_from_polygons, rle_from_polygon};
use uoais::data::uoais_sim::UoaisSimDataset;
use uoais::structures::rle::Rle;
use uoais_dev::fixture::test_fixture_dir;

/// `pycocotools.mask.frPyObjects([poly], 23, 31)[0]["counts"]` for 50 polygons (fixed shapes,
/// random ones, stars, shapes crossing the image border, a repeated-vertex-free degenerate box).
const POLYGON_GOLDEN: &str = r#"[[[2,2,20,3,10,18],"`11f02N2N2N2N2N2N2N01N1N2O1N2O1N2O1N2Ok7"],
[[0,0,31,0,31,23,0,23],"0Yf0"],
[[-5,-3,40,4,12,30],"07`02N2N2N2N2N2N2Nj5OWJ00000O1O1O1O2N1O1O100O1O2NN"],
[[3.3,4.7,17.9,2.2,25.1,15.5,14.4,9.9,6.6,19.8],"Q35a06K4L00N2O1O001N2O1O11N1010O2O1N2O0O2O1Nl3"],
[[5,5,5,5,15,5,15,15,5,15],"h3:=00000000000000000[;"],
[[25.52,16.69,23.07,13.44,19.69,14.17,21.54,6.88,26.41,9.82,27.04,10.36,36.88,9.92],"g>3`040O2000O10O0O100O10F"],
[[15.23,16.98,-1.63,13.22,6.59,23.27,-1.5,17.05,29.93,3.05,30.92,23.04,-3.28,17.93],">112a0O_OOb00A0=0B2=NC0N0?0C0>1A0?0A1>OB1=1BO>1BO=2CN=2CN<701N10000O100O101N100O10000O101N1:F"],
[[15.63,9.54,3.93,6.07,27.44,5.81,1.81,17.65,13.49,20.77,5.19,5.91,27.2,11.72],"o11f00O101FNL330K052HO8LG;8EH50O82KL5OH25N20I1`0O@1`00@Na02_ONa02200000]ONa01@O`01300O10]3"],
[[14.25,7.02,22.06,-3.94,18.42,4.57],"X:1e0001N1000Oo7"],
[[32.52,13.24,5.37,18.98,22.3,17.21,14.09,2.88,21.0,-0.68,23.0,15.7,10.68,20.75],"Z61f00]10cN0B050J25NK43MK62JO70IO:OF1<MC8;9G^ONd001000O01000P1"],
[[3.57,8.1,27.12,7.79,23.82,14.99,32.7,26.74,24.22,21.07],"T31f0001O1O001O001O1O001O1O001O001O1O001O1OHI07NL23L03<O0O1O1"],
[[19.63,24.98,15.95,23.84,28.67,17.74],"[>1f00O100O01O00g00m0"],
[[-3.96,9.03,20.63,24.98,32.02,6.15],"93d00O2O1O001O1O001O1O001O1O001N2O001O00000000O1N2N2O1N2O0O2N2OK"],
[[3.32,21.52,2.13,8.56,-1.13,22.6,28.32,0.33],"`05>40O8JN10O0000001O0001O01O00000010O00000S20U2"],
[[18.68,12.45,12.24,12.25,13.4,6.8,5.78,7.24,13.96,1.79,20.43,0.92,18.32,4.29,18.16,5.05],"W51e0100O1O100AM990000O1000HJO6OV8"],
[[26.95,8.37,19.17,18.86,15.55,17.41,23.2,-3.82],"o;3a03M3N2M2N20O2O1O5J5Lf2"],
[[-2.48,0.62,4.33,2.3,-2.09,2.73,19.44,23.47,9.63,7.36],"1111c02O11OO10000O100O11O001O1O001O1N10f8"],
[[32.09,21.11,26.56,19.86,17.43,26.36,15.68,18.26,10.86,17.73,16.89,17.12,19.44,7.48],"c:1f0004I4L3L42N1O1O1N2N2O1N2O1O100O]O"],
[[16.67,10.79,28.49,-3.38,17.72,11.21,19.32,18.62,16.46,13.45],"l;1d04LMD19O7O1000e00[O0d3"],
[[19.99,3.69,17.55,16.84,3.45,26.7,25.11,25.62,7.46,9.75,6.2,-2.55],"Z41f09G1O1N101N2NCK;4EL<2EO;OF1`00J0E155JK0;07O1Oi5"],
[[4.27,15.6,-2.96,6.73,-8.38,5.58,-3.77,4.31,-0.65,3.29],"65d0O2N2Omb0"],
[[15.05,24.6,3.86,18.71,5.79,2.0],"Y368:O02O2M2O1N3N1N3Mb;"],
[[8.63,-1.12,32.48,7.32,2.86,-4.0,-1.64,2.65],"02e000O10_60PK000YO0g00g2"],
[[27.29,29.22,16.7,26.53,10.54,22.21,10.75,14.6,18.83,19.55,20.73,12.23,21.29,17.22],"\\88`0O001O001O1O00N2L45K2N2N[4"],
[[14.84,8.03,32.95,7.6,30.31,8.98,10.57,7.2,-1.66,4.6],"W51Z40Z40RH000000000H"],
[[-1.57,12.79,13.25,-3.22,2.08,24.48,1.21,7.57,33.08,-0.49,11.98,20.83,-3.26,-1.9,32.27,17.21],"038O32HN0O74GL49ML32OLMN423NJ21N7OH5OK;0F4<MD04O330OM140KMO0450L030M0200OO21NN33LL5462CJ76HL75GL99OKIL73JM62LM42NM130M022NM14OL06OI18OH"],
[[9.9,15.15,-0.92,17.22,-3.27,9.31,7.94,8.34],"98?0000O100000O12M4Mf>"],
[[3.4,6.3,12.59,7.97,22.6,20.44,9.08,9.68,-1.38,7.37,32.93,11.57,17.73,14.79],"T31e01000O11O01O[O0c00^O0a0070I0@0?1@0`01_ONa03_OM`06OMBN=2EM:350001N100000000O10E"],
[[18.12,20.94,6.12,5.81,30.59,11.5,33.43,0.31,26.54,10.66,14.48,23.31,1.1,11.95],"b21g00O10OG0K141KO51J051KO42KO43KM53JN53KL55KI69HF9<1M2O1O1O2N1O1O1Og00YO1N2O2J"],
[[12.82,24.36,13.86,28.1,9.13,20.32,4.0,8.8,5.61,8.39],"U31e030010O000000NP="],
[[-2.64,-1.82,2.15,1.64,28.7,3.57,28.19,-3.81],"g01f01O00000000000000000000001O000000000000000000000000001]1"],
[[-1.63,24.88,27.87,-3.52,32.33,3.02,6.32,14.12,3.99,26.22,10.28,13.7],"V44>32N1O2N1Oh00YO001O001O00100O001O001O0100O10000O100"],
[[25.83,11.17,11.79,-3.85,20.59,-0.96],"`;1f01O1O1O1010O2N1O1OX3"],
[[21.52,4.1,7.85,11.97,-1.33,14.23,3.11,3.87,31.1,14.22,5.51,17.67,34.87,23.83],":4a02M201001O0OFJ56KJ65JK64KL53LN41LO40M04OL1<101FNM22ON12ON111N010O002NO30M05NK26NI38KH59JG6=0NJC6`000O"],
[[27.15,6.31,18.74,14.13,-0.55,17.47,16.32,12.18,24.75,-1.6],"n11f0000f00ZO000O1000O010000O100N101N1O2O0O100002N4Li2"],
[[34.78,8.74,29.04,9.1,26.88,10.4,23.54,9.66,28.26,6.53,31.89,2.17,34.56,4.58,34.06,6.06],"aa01e0100O1O001O1L"],
[[24.52,19.04,30.97,10.54,5.3,24.25,30.49,-0.07],"g51e01O00001O001O001O001O001O010O001O000EJ6:1JIM71LN40NOj0"],
[[21.74,21.44,33.45,-3.34,3.38,9.11,17.48,20.13,17.71,12.08],"U31e02O1N101O1N2O0O2O1O1N2O0O01L42M3N3L01N1O2M3N2N2N2N2N2"],
[[11.12,21.84,2.18,25.14,5.06,18.05,4.31,15.9],"k21c03N21O1O001N2Og="],
[[28.08,-3.81,31.5,-1.19,7.94,11.08,12.53,2.68],"R61d01O2O0O2O010O0100O010O100O100O100O100O10^1"],
[[24.44,22.01,4.87,1.11,16.24,0.61,32.64,22.39,28.56,8.76,26.69,8.14,13.86,-0.71],"d31f01O1O1O1O1O1O1O1N22N100OKIJ65KL44LN22ON0110N021MO49100O2O02N2O_O"],
[[27.47,13.88,21.57,12.05,19.29,12.07,14.83,13.63,17.22,7.92,18.75,5.0,20.46,0.26],"U;1d02M3N1O2M32N2N2O1N2N2N`2"],
[[16.73,26.86,2.59,22.15,26.22,14.63],"b31e010000O10000O10000O10000O10000O01O1N101Ol3"],
[[16.28,-0.81,18.19,26.66,24.44,10.46,13.27,22.96,-3.76,2.2],"25a02O2N1O1O1O2N1N2O1O2N1O1Of01XO4L?A15J1ON2O0O2Oh4"],
[[39.53,17.97,36.47,17.83,31.61,16.49,22.37,15.92,26.25,7.48,32.38,14.02],"n`03b02N2O11O1O1O1OD"],
[[2.09,22.19,4.66,12.69,25.79,-0.35,14.62,22.87,9.84,20.72],"R22b03L4O1O010O100O1O101N101NO1O2N1O2N1O1O2M2O2N[4"],
[[13.72,25.24,11.62,21.5,-1.05,6.51,1.68,8.52,11.81,3.46,12.34,17.13,18.52,3.55,23.74,17.97],"o01f01O2M2O1N2O2M2O1N2O1<EL2M3N2N2N1O22M4L4M2M4La4"],
[[17.56,13.78,12.34,9.22,18.68,1.85],"c92d02M3N2N2NFm8"],
[[10.91,11.99,19.95,8.35,22.68,-3.29,32.14,10.3,13.5,9.85],"X81\\10ZO0]10cN000M3L4N200001O1O2N1O2N1OH"],
[[27.78,10.04,-0.27,6.85,14.92,7.15,-0.0,23.55,1.89,18.6,12.55,11.36,22.41,-3.47,15.09,10.23],"f01c0200001O0OI0J070800000^O0=0B0?0@0a00^O0c0022LO@O?1BO=0E090I0?0000000h4"]]"#;

#[test]
fn polygons_rasterise_like_pycocotools() {
    let cases: Vec<(Vec<f64>, String)> = serde_json::from_str(POLYGON_GOLDEN).unwrap();
    let mut bad = 0;
    for (i, (poly, expected)) in cases.iter().enumerate() {
        let ours = rle_from_polygon(poly, 23, 31).to_counts_string();
        if &ours != expected {
            bad += 1;
            println!("case {i}: ours {ours} pycocotools {expected}");
        }
    }
    println!("{} polygons, {bad} differ", cases.len());
    assert_eq!(bad, 0);
    // Two overlapping squares merged by union (pycocotools merge(frPyObjects(...))).
    let m = mask_from_polygons(&[vec![2., 2., 10., 2., 10., 10., 2., 10.], vec![8., 8., 20., 8., 20., 20., 8., 20.]], 23, 31);
    let rle = Rle::encode(&m, 23, 31).unwrap();
    assert_eq!(rle.area(), 204);
    assert_eq!(rle.to_counts_string(), "`18?0000000000:F06J000000000000000000e7");
}

fn tiny_dataset() -> std::path::PathBuf {
    test_fixture_dir("tiny_rgbd").join("tiny_dataset")
}

#[test]
fn reads_the_official_example_dataset() {
    let ds = UoaisSimDataset::open(&tiny_dataset(), "train").expect("open tiny_dataset");
    assert_eq!(ds.len(), 3);
    assert_eq!(ds.images.iter().map(|i| i.id).collect::<Vec<_>>(), vec![1, 2, 3]);
    assert_eq!(ds.images.iter().map(|i| i.annotations.len()).sum::<usize>(), 18);
    assert_eq!(ds.images[0].file_name, "bin/color/000000.png");
    let mut total = 0;
    for i in 0..ds.len() {
        let s = ds.get(i).unwrap();
        assert_eq!((s.height, s.width), (480, 640));
        assert_eq!(s.colour.len(), 480 * 640 * 3);
        assert_eq!(s.depth.len(), 480 * 640);
        let valid: Vec<u16> = s.depth.iter().copied().filter(|&d| d > 0).collect();
        assert!(!valid.is_empty());
        println!("image {}: depth {}..{} (0.1 mm), {} instances", s.image_id, valid.iter().min().unwrap(), valid.iter().max().unwrap(), s.instances.len());
        for inst in &s.instances {
            let area = |m: &[u8]| m.iter().map(|&v| v as u64).sum::<u64>();
            let (a, v, o) = (area(&inst.amodal), area(&inst.visible), area(&inst.occluded));
            // The fixture's occluded mask is exactly amodal minus visible.
            for p in 0..inst.amodal.len() {
                assert!(inst.visible[p] <= inst.amodal[p], "visible outside amodal");
                assert_eq!(inst.occluded[p], inst.amodal[p] & (1 - inst.visible[p]));
            }
            assert_eq!(a, v + o);
            // occluded_rate is stored rounded to 4 decimals.
            assert!((inst.occluded_rate - (1.0 - v as f64 / a as f64)).abs() < 1e-4, "{} vs {}", inst.occluded_rate, 1.0 - v as f64 / a as f64);
            assert_eq!(inst.is_occluded, inst.occluded_rate >= 0.05);
            // bbox = pycocotools toBbox of the amodal mask.
            let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
            for (p, _) in inst.amodal.iter().enumerate().filter(|(_, &m)| m != 0) {
                let (x, y) = (p % 640, p / 640);
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            }
            assert_eq!(inst.bbox, [x0 as f64, y0 as f64, (x1 - x0 + 1) as f64, (y1 - y0 + 1) as f64]);
            total += 1;
        }
        if i == 0 {
            // pycocotools: decode(segmentation).sum() = 9360, decode(visible_mask).sum() = 5057.
            let first = &s.instances[0];
            assert_eq!(first.amodal.iter().map(|&v| v as u64).sum::<u64>(), 9360);
            assert_eq!(first.visible.iter().map(|&v| v as u64).sum::<u64>(), 5057);
            assert_eq!(first.occluded_rate, 0.4597);
        }
    }
    assert_eq!(total, 18);
}

/// Writes a one-image dataset with the given annotation JSON text under `dir`.
fn write_dataset(dir: &Path, json: &str, image: bool) {
    std::fs::create_dir_all(dir.join("annotations")).unwrap();
    std::fs::write(dir.join("annotations/coco_anns_uoais_sim_val.json"), json).unwrap();
    if image {
        let c = dir.join("val/tabletop/color");
        let d = dir.join("val/tabletop/depth");
        std::fs::create_dir_all(&c).unwrap();
        std::fs::create_dir_all(&d).unwrap();
        image::RgbImage::from_pixel(6, 4, image::Rgb([10, 20, 30])).save(c.join("0.png")).unwrap();
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(6, 4, image::Luma([5000])).save(d.join("0.png")).unwrap();
    }
}

fn json_with(annotations: &str) -> String {
    format!(
        r#"{{"images":[{{"id":7,"file_name":"tabletop/color/0.png","depth_file_name":"tabletop/depth/0.png","height":4,"width":6}}],
            "annotations":[{annotations}],"categories":[{{"id":1,"name":"object"}}]}}"#
    )
}

#[test]
fn uncompressed_rle_and_polygons_decode_to_the_same_mask() {
    // A 2×2 square at x 1..2, y 1..2 of a 4×6 image, three ways.
    let mut m = vec![0u8; 24];
    for (x, y) in [(1, 1), (2, 1), (1, 2), (2, 2)] {
        m[y * 6 + x] = 1;
    }
    let rle = Rle::encode(&m, 4, 6).unwrap();
    let runs = format!("{:?}", rle.counts);
    let s = rle.to_counts_string();
    let ann = format!(
        r#"{{"id":1,"image_id":7,"category_id":1,"iscrowd":0,"bbox":[1,1,2,2],
            "segmentation":{{"size":[4,6],"counts":{runs}}},
            "visible_mask":{{"size":[4,6],"counts":"{s}"}},
            "occluded_mask":[[0.5,0.5,0.5,0.5,0.5,0.5]],
            "occluded_rate":0.0}},
           {{"id":2,"image_id":7,"bbox":[1,1,2,2],
            "segmentation":[[0.5,0.5,2.5,0.5,2.5,2.5,0.5,2.5]],
            "visible_mask":{{"size":[4,6],"counts":"{s}"}},
            "occluded_rate":0.5}}"#
    );
    let dir = tempfile::tempdir().unwrap();
    write_dataset(dir.path(), &json_with(&ann), true);
    let ds = UoaisSimDataset::open(dir.path(), "val").unwrap();
    let s0 = ds.get(0).unwrap();
    assert_eq!(s0.colour[..3], [10, 20, 30]);
    assert_eq!(s0.depth[0], 5000);
    assert_eq!(s0.instances[0].amodal, m);
    assert_eq!(s0.instances[0].visible, m);
    assert!(s0.instances[0].occluded.iter().all(|&v| v == 0), "degenerate polygon covers nothing");
    // pycocotools' polygon fill of the box [0.5, 2.5]² covers pixel centres 1..2.
    assert_eq!(s0.instances[1].amodal, m);
    assert!(!s0.instances[0].is_occluded && s0.instances[1].is_occluded);
    // Missing occluded_mask: derived as amodal ∧ ¬visible (all zero here).
    assert!(s0.instances[1].occluded.iter().all(|&v| v == 0));
}

fn open_err(json: &str, image: bool) -> String {
    let dir = tempfile::tempdir().unwrap();
    write_dataset(dir.path(), json, image);
    let e = UoaisSimDataset::open(dir.path(), "val").expect_err("must fail");
    format!("{e:#}")
}

#[test]
fn malformed_input_gives_clear_errors() {
    let ok_ann = |id: u64| {
        format!(
            r#"{{"id":{id},"image_id":7,"bbox":[0,0,1,1],"segmentation":{{"size":[4,6],"counts":"01g0"}},
                "visible_mask":{{"size":[4,6],"counts":"01g0"}},"occluded_rate":0.0}}"#
        )
    };
    let e = open_err("{\"images\": [", true);
    assert!(e.contains("not a UOAIS-Sim annotation file"), "{e}");
    let e = open_err(&json_with(&format!("{},{}", ok_ann(3), ok_ann(3))), true);
    assert!(e.contains("duplicate annotation id 3"), "{e}");
    let e = open_err(&json_with(&ok_ann(1)), false);
    assert!(e.contains("missing"), "{e}");
    let e = open_err(&json_with(&ok_ann(1).replacen("[4,6]", "[5,6]", 1)), true);
    assert!(e.contains("mask size 5x6 differs"), "{e}");
    let e = open_err(&json_with(&ok_ann(1).replace("\"image_id\":7", "\"image_id\":8")), true);
    assert!(e.contains("refers to image 8"), "{e}");
    let dup_img = json_with(&ok_ann(1)).replacen(
        "\"images\":[{",
        "\"images\":[{\"id\":7,\"file_name\":\"a\",\"depth_file_name\":\"b\",\"height\":4,\"width\":6},{",
        1,
    );
    let e = open_err(&dup_img, true);
    assert!(e.contains("duplicate image id 7"), "{e}");
    let e = open_err(&json_with(&ok_ann(1).replace("\"occluded_rate\":0.0", "\"occluded_rate\":0.0,\"ignore\":1")), true);
    assert!(e.contains("ignore"), "{e}");
    let e = open_err(&json_with(&ok_ann(1).replace("\"segmentation\":{\"size\":[4,6],\"counts\":\"01g0\"}", "\"segmentation\":[[1,2,3]]")), true);
    assert!(e.contains("polygon has 3 coordinates"), "{e}");
    // A counts string that does not fill the image: caught when the sample is decoded.
    let dir = tempfile::tempdir().unwrap();
    write_dataset(dir.path(), &json_with(&ok_ann(1).replacen("\"01g0\"", "\"01\"", 1)), true);
    let ds = UoaisSimDataset::open(dir.path(), "val").unwrap();
    let e = format!("{:#}", ds.get(0).expect_err("bad RLE"));
    assert!(e.contains("annotation 1: cannot decode segmentation"), "{e}");
    assert!(ds.get(5).is_err());
}
