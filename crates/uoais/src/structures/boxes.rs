//! Box geometry on plain XYXY `[f32; 4]` boxes, with detectron2 `structures/boxes.py`
//! semantics (no "+1" anywhere, f32 arithmetic in the reference's operation order).

/// Width · height (detectron2 `Boxes.area`); negative for inverted boxes, as in the reference.
pub fn area(b: &[f32; 4]) -> f32 {
    (b[2] - b[0]) * (b[3] - b[1])
}

/// Areas of many boxes.
pub fn areas(boxes: &[[f32; 4]]) -> Vec<f32> {
    boxes.iter().map(area).collect()
}

/// Intersection area of two boxes (0 when they do not overlap).
pub fn intersection(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    w * h
}

/// IoU of two boxes given their areas; 0 where the intersection is 0, so two empty boxes give
/// 0 rather than NaN (detectron2 `pairwise_iou` uses `torch.where(inter > 0, …, 0)`).
fn iou_with_areas(a: &[f32; 4], area_a: f32, b: &[f32; 4], area_b: f32) -> f32 {
    let inter = intersection(a, b);
    if inter > 0.0 {
        inter / (area_a + area_b - inter)
    } else {
        0.0
    }
}

/// IoU of two boxes.
pub fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    iou_with_areas(a, area(a), b, area(b))
}

/// The `a.len() × b.len()` IoU matrix (detectron2 `pairwise_iou`): row i, column j is the IoU of
/// `a[i]` and `b[j]`.
pub fn pairwise_iou(a: &[[f32; 4]], b: &[[f32; 4]]) -> Vec<Vec<f32>> {
    let area_b = areas(b);
    a.iter()
        .map(|ba| {
            let area_a = area(ba);
            b.iter().zip(&area_b).map(|(bb, &ab)| iou_with_areas(ba, area_a, bb, ab)).collect()
        })
        .collect()
}

/// The `a.len() × b.len()` intersection-over-area-of-b matrix (detectron2 `pairwise_ioa`,
/// used for crowd regions): 0 where the intersection is 0.
pub fn pairwise_ioa(a: &[[f32; 4]], b: &[[f32; 4]]) -> Vec<Vec<f32>> {
    let area_b = areas(b);
    a.iter()
        .map(|ba| {
            b.iter()
                .zip(&area_b)
                .map(|(bb, &ab)| {
                    let inter = intersection(ba, bb);
                    if inter > 0.0 {
                        inter / ab
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_of_known_boxes() {
        let a = [[0.0, 0.0, 2.0, 2.0], [10.0, 10.0, 11.0, 11.0]];
        let b = [[1.0, 1.0, 3.0, 3.0], [0.0, 0.0, 2.0, 2.0], [5.0, 5.0, 5.0, 9.0]];
        let m = pairwise_iou(&a, &b);
        assert_eq!(m.len(), 2);
        assert_eq!(m[0].len(), 3);
        assert!((m[0][0] - 1.0 / 7.0).abs() < 1e-7);
        assert_eq!(m[0][1], 1.0);
        assert_eq!(m[0][2], 0.0);
        assert_eq!(m[1], vec![0.0, 0.0, 0.0]);
        assert_eq!(area(&a[0]), 4.0);
    }

    #[test]
    fn empty_boxes_give_zero_not_nan() {
        let z = [[3.0, 3.0, 3.0, 3.0]];
        assert_eq!(pairwise_iou(&z, &z), vec![vec![0.0]]);
        assert_eq!(pairwise_ioa(&z, &z), vec![vec![0.0]]);
    }

    #[test]
    fn ioa_divides_by_second_area() {
        let a = [[0.0, 0.0, 4.0, 4.0]];
        let b = [[0.0, 0.0, 2.0, 1.0]];
        assert_eq!(pairwise_ioa(&a, &b), vec![vec![1.0]]);
        assert_eq!(pairwise_ioa(&b, &a), vec![vec![2.0 / 16.0]]);
    }
}
