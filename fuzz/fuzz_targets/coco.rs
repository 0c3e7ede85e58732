// COCO ground truth and detection results (the WISDOM evaluation's inputs): the input as a
// ground-truth file, and as a results file scored against a small fixed ground truth.
#![no_main]
use libfuzzer_sys::fuzz_target;
use uoais::data::coco::{load_results, read_results, CocoApi, CocoGt};
mod common;

const GT: &str = r#"{"images": [{"id": 1, "height": 4, "width": 4}], "categories": [{"id": 1}],
 "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "iscrowd": 0, "area": 4, "bbox": [0, 0, 2, 2],
 "segmentation": {"size": [4, 4], "counts": [0, 2, 2, 2, 10]}}]}"#;

fuzz_target!(|data: &[u8]| {
    for api in [CocoApi::Stock, CocoApi::Uoais] {
        if let Ok(v) = serde_json::from_slice::<serde_json::Value>(data) {
            let _ = CocoGt::from_value(&v, "segmentation", api, &|_| true);
        }
        let gt_value: serde_json::Value = serde_json::from_str(GT).unwrap();
        let gt = CocoGt::from_value(&gt_value, "segmentation", api, &|_| true).unwrap();
        if let Ok(raw) = read_results(&common::as_file(data, "json")) {
            let _ = load_results(&gt, raw, api);
        }
    }
});
