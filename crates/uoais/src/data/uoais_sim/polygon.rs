//! Polygon → COCO RLE exactly as pycocotools `frPyObjects` / `rleFrPoly` (maskApi.c) does it:
//! the outline is upsampled ×5 onto an integer grid, walked densely, and the points where it
//! crosses a pixel column at a pixel-centre abscissa become run boundaries (even–odd fill).
//! Several polygons of one object are merged by union, as `annToRLE` does.
//!
//! One deliberate difference: a zero-length edge (repeated vertex) divides 0 by 0 in the C code
//! and converts the NaN to int (undefined behaviour in C); here its slope is 0.

use crate::structures::rle::Rle;

/// RLE of one polygon `[x0, y0, x1, y1, …]` (pixel coordinates) in an `h × w` image.
pub fn rle_from_polygon(xy: &[f64], h: usize, w: usize) -> Rle {
    let scale = 5.0f64;
    let k = xy.len() / 2;
    // C casts truncate toward zero, which `as i64` also does.
    let mut x: Vec<i64> = (0..k).map(|j| (scale * xy[2 * j] + 0.5) as i64).collect();
    let mut y: Vec<i64> = (0..k).map(|j| (scale * xy[2 * j + 1] + 0.5) as i64).collect();
    if k == 0 {
        return Rle { height: h, width: w, counts: vec![(h * w) as u32] };
    }
    x.push(x[0]);
    y.push(y[0]);
    let mut u: Vec<i64> = Vec::new();
    let mut v: Vec<i64> = Vec::new();
    for j in 0..k {
        let (mut xs, mut xe, mut ys, mut ye) = (x[j], x[j + 1], y[j], y[j + 1]);
        let (dx, dy) = ((xe - xs).abs(), (ys - ye).abs());
        let flip = (dx >= dy && xs > xe) || (dx < dy && ys > ye);
        if flip {
            std::mem::swap(&mut xs, &mut xe);
            std::mem::swap(&mut ys, &mut ye);
        }
        let s = if dx >= dy {
            if dx == 0 { 0.0 } else { (ye - ys) as f64 / dx as f64 }
        } else {
            (xe - xs) as f64 / dy as f64
        };
        if dx >= dy {
            for d in 0..=dx {
                let t = if flip { dx - d } else { d };
                u.push(t + xs);
                v.push((ys as f64 + s * t as f64 + 0.5) as i64);
            }
        } else {
            for d in 0..=dy {
                let t = if flip { dy - d } else { d };
                v.push(t + ys);
                u.push((xs as f64 + s * t as f64 + 0.5) as i64);
            }
        }
    }
    // Points along the y-boundary, downsampled back to pixel columns.
    let mut a: Vec<u64> = Vec::new();
    for j in 1..u.len() {
        if u[j] == u[j - 1] {
            continue;
        }
        let xd = (if u[j] < u[j - 1] { u[j] } else { u[j] - 1 }) as f64;
        let xd = (xd + 0.5) / scale - 0.5;
        if xd.floor() != xd || xd < 0.0 || xd > (w as f64 - 1.0) {
            continue;
        }
        let yd = (if v[j] < v[j - 1] { v[j] } else { v[j - 1] }) as f64;
        let mut yd = (yd + 0.5) / scale - 0.5;
        if yd < 0.0 {
            yd = 0.0;
        } else if yd > h as f64 {
            yd = h as f64;
        }
        let yd = yd.ceil();
        a.push((xd as u64) * h as u64 + yd as u64);
    }
    a.push((h * w) as u64);
    a.sort_unstable();
    let mut p = 0u64;
    for e in a.iter_mut() {
        let t = *e;
        *e -= p;
        p = t;
    }
    // Zero-length runs merge their neighbours (toggle twice = no toggle).
    let mut b: Vec<u64> = vec![a[0]];
    let mut j = 1;
    while j < a.len() {
        if a[j] > 0 {
            b.push(a[j]);
            j += 1;
        } else {
            j += 1;
            if j < a.len() {
                if let Some(last) = b.last_mut() {
                    *last += a[j];
                }
                j += 1;
            }
        }
    }
    Rle { height: h, width: w, counts: b.into_iter().map(|c| c as u32).collect() }
}

/// Union of several polygons (pycocotools `merge(frPyObjects(polys, h, w))`), as a 0/1 mask.
pub fn mask_from_polygons(polys: &[Vec<f64>], h: usize, w: usize) -> Vec<u8> {
    let mut mask = vec![0u8; h * w];
    for poly in polys {
        let rle = rle_from_polygon(poly, h, w);
        // Counts sum to h·w by construction, so decoding cannot fail.
        if let Ok(m) = rle.decode() {
            for (o, v) in mask.iter_mut().zip(m) {
                *o |= v;
            }
        }
    }
    mask
}
