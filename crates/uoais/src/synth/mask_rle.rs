//! COCO RLE of a mask known to be zero outside a box: the same runs as `Rle::encode`, but only
//! the box is scanned (a full column-major scan of a 640×480 mask per instance and mask kind
//! was a sizeable part of the generation time).

use crate::structures::rle::Rle;

/// `bbox` is COCO XYWH (pycocotools `toBbox`: integer corners, w = x_max − x_min + 1); an empty
/// box (w or h = 0) means an empty mask. Pixels outside the box must be 0.
pub fn encode_within(mask: &[u8], height: usize, width: usize, bbox: [f64; 4]) -> Rle {
    let mut counts: Vec<u32> = Vec::new();
    let mut current = 0u8;
    let mut run = 0u32;
    let mut push = |v: u8, n: u32, counts: &mut Vec<u32>| {
        if n == 0 {
            return;
        }
        if v != current {
            counts.push(run);
            run = 0;
            current = v;
        }
        run += n;
    };
    let (bw, bh) = (bbox[2] as usize, bbox[3] as usize);
    if bw == 0 || bh == 0 {
        push(0, (height * width) as u32, &mut counts);
    } else {
        let (x0, y0) = (bbox[0] as usize, bbox[1] as usize);
        let (x1, y1) = ((x0 + bw).min(width), (y0 + bh).min(height));
        push(0, (x0 * height) as u32, &mut counts);
        for x in x0..x1 {
            push(0, y0 as u32, &mut counts);
            for y in y0..y1 {
                push((mask[y * width + x] != 0) as u8, 1, &mut counts);
            }
            push(0, (height - y1) as u32, &mut counts);
        }
        push(0, ((width - x1) * height) as u32, &mut counts);
    }
    counts.push(run);
    Rle { height, width, counts }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::annotate::coco_bbox;

    #[test]
    fn matches_the_full_scan() {
        let (h, w) = (13, 17);
        for seed in 0..50u64 {
            let mut mask = vec![0u8; h * w];
            let (cx, cy, r) = ((seed * 7 % 17) as i64, (seed * 5 % 13) as i64, (seed % 6) as i64);
            for y in 0..h as i64 {
                for x in 0..w as i64 {
                    if (x - cx).abs() + (y - cy).abs() <= r && (x * 3 + y + seed as i64) % 4 != 0 {
                        mask[(y * w as i64 + x) as usize] = 1;
                    }
                }
            }
            let full = Rle::encode(&mask, h, w).unwrap();
            assert_eq!(encode_within(&mask, h, w, coco_bbox(&mask, w)), full, "seed {seed}");
        }
        let empty = vec![0u8; h * w];
        assert_eq!(encode_within(&empty, h, w, [0.0; 4]), Rle::encode(&empty, h, w).unwrap());
        let all = vec![1u8; h * w];
        assert_eq!(encode_within(&all, h, w, coco_bbox(&all, w)), Rle::encode(&all, h, w).unwrap());
    }
}
