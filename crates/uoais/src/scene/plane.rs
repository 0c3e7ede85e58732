//! The table-plane filter of the official ROS node (spec §13): RANSAC on the back-projected
//! depth (`distance_threshold` 0.003 m, `ransac_n` 3, `num_iterations` 10 as the node), then
//! the demo-row filter of §12.3: an instance whose visible mask lies less than half off the
//! plane is dropped. Unlike the official code (Open3D, unseeded) the sampling is seeded
//! (ChaCha8) so results repeat, and — as Open3D's `segment_plane` does after its iterations —
//! the best plane is refined by least squares on its inliers.

use super::geometry::Intrinsics;
use crate::structures::{AmodalInstances, BitMask};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlaneOptions {
    /// Inlier distance (m): the node's `ransac_threshold`, default 0.003.
    pub distance_threshold_m: f64,
    /// RANSAC iterations (the node: 10).
    pub iterations: usize,
    pub seed: u64,
    /// An instance is kept when at least this fraction of its visible pixels is off the plane
    /// (§12.3: 0.5).
    pub min_off_plane: f64,
    /// Depth beyond this (m) is ignored (Open3D's default truncation 3.0 m).
    pub max_depth_m: f64,
}

impl Default for PlaneOptions {
    fn default() -> Self {
        PlaneOptions { distance_threshold_m: 0.003, iterations: 10, seed: 0, min_off_plane: 0.5, max_depth_m: 3.0 }
    }
}

/// A plane `n · p + d = 0` in the camera frame (m), `n` unit length, oriented towards the camera
/// (`d > 0`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    pub normal: [f64; 3],
    pub d: f64,
    pub inliers: usize,
    pub points: usize,
}

impl Plane {
    pub fn distance(&self, p: [f64; 3]) -> f64 {
        self.normal[0] * p[0] + self.normal[1] * p[1] + self.normal[2] * p[2] + self.d
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn plane_through(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> Option<([f64; 3], f64)> {
    let n = cross(sub(b, a), sub(c, a));
    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if !(l > 1e-12) {
        return None;
    }
    let n = [n[0] / l, n[1] / l, n[2] / l];
    Some((n, -(n[0] * a[0] + n[1] * a[1] + n[2] * a[2])))
}

/// Eigenvector of the smallest eigenvalue of a symmetric 3×3 matrix (cyclic Jacobi).
fn smallest_eigenvector(mut a: [[f64; 3]; 3]) -> [f64; 3] {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        if off < 1e-18 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            let mut b = a;
            for k in 0..3 {
                b[k][p] = c * a[k][p] - s * a[k][q];
                b[k][q] = s * a[k][p] + c * a[k][q];
            }
            let mut e = b;
            for k in 0..3 {
                e[p][k] = c * b[p][k] - s * b[q][k];
                e[q][k] = s * b[p][k] + c * b[q][k];
            }
            a = e;
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let k = (0..3).min_by(|&i, &j| a[i][i].total_cmp(&a[j][j])).unwrap_or(0);
    [v[0][k], v[1][k], v[2][k]]
}

/// Least-squares plane through `pts`.
fn refine(pts: &[[f64; 3]]) -> Option<([f64; 3], f64)> {
    if pts.len() < 3 {
        return None;
    }
    let n = pts.len() as f64;
    let mut c = [0.0; 3];
    for p in pts {
        (0..3).for_each(|a| c[a] += p[a] / n);
    }
    let mut m = [[0.0; 3]; 3];
    for p in pts {
        let q = sub(*p, c);
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += q[i] * q[j];
            }
        }
    }
    let nv = smallest_eigenvector(m);
    let l = (nv[0] * nv[0] + nv[1] * nv[1] + nv[2] * nv[2]).sqrt();
    if !(l > 0.0) {
        return None;
    }
    let nv = [nv[0] / l, nv[1] / l, nv[2] / l];
    Some((nv, -(nv[0] * c[0] + nv[1] * c[1] + nv[2] * c[2])))
}

/// RANSAC plane of `pts` (m).
pub fn fit_plane(pts: &[[f64; 3]], opts: &PlaneOptions) -> Option<Plane> {
    if pts.len() < 3 {
        return None;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed);
    let t = opts.distance_threshold_m;
    let mut best: Option<(usize, [f64; 3], f64)> = None;
    for _ in 0..opts.iterations.max(1) {
        let (i, j, k) = (rng.gen_range(0..pts.len()), rng.gen_range(0..pts.len()), rng.gen_range(0..pts.len()));
        let Some((n, d)) = plane_through(pts[i], pts[j], pts[k]) else { continue };
        let count = pts.iter().filter(|p| (n[0] * p[0] + n[1] * p[1] + n[2] * p[2] + d).abs() <= t).count();
        if best.as_ref().is_none_or(|b| count > b.0) {
            best = Some((count, n, d));
        }
    }
    let (_, n, d) = best?;
    let inl: Vec<[f64; 3]> = pts.iter().copied().filter(|p| (n[0] * p[0] + n[1] * p[1] + n[2] * p[2] + d).abs() <= t).collect();
    let (mut n, mut d) = refine(&inl).unwrap_or((n, d));
    if d < 0.0 {
        n = n.map(|v| -v);
        d = -d;
    }
    let inliers = pts.iter().filter(|p| (n[0] * p[0] + n[1] * p[1] + n[2] * p[2] + d).abs() <= t).count();
    Some(Plane { normal: n, d, inliers, points: pts.len() })
}

/// The plane of a whole depth image (mm, row-major `height × width`) and the mask of its inliers.
pub fn fit_table_plane(depth_mm: &[f32], height: usize, width: usize, k: &Intrinsics, opts: &PlaneOptions) -> Option<(Plane, BitMask)> {
    let mut pts = Vec::new();
    let mut pix = Vec::new();
    for y in 0..height {
        for x in 0..width {
            let d = depth_mm[y * width + x];
            if d.is_finite() && d > 0.0 && (d as f64) / 1000.0 <= opts.max_depth_m {
                pts.push(k.back_project(x as f64, y as f64, d as f64 / 1000.0));
                pix.push((y, x));
            }
        }
    }
    let plane = fit_plane(&pts, opts)?;
    let mut on = BitMask::new(height, width);
    for (p, &(y, x)) in pts.iter().zip(&pix) {
        if plane.distance(*p).abs() <= opts.distance_threshold_m {
            on.set(y, x, true);
        }
    }
    Some((plane, on))
}

/// Drops the instances whose visible mask lies less than `min_off_plane` off the plane
/// (§12.3's demo-row rule with the plane's complement as the foreground); returns how many.
/// The ROS node's table-plane filter on one frame: fits the plane to `depth_mm` (row-major, the
/// instances' frame) and drops the instances lying mostly on it. `None` when no plane was found
/// (too few valid depth points); the instances are then kept.
pub fn table_plane_filter(inst: &mut AmodalInstances, depth_mm: &[f32], k: &Intrinsics, opts: &PlaneOptions) -> Option<super::geometry::TablePlane> {
    let (h, w) = inst.image_size;
    if depth_mm.len() != h * w {
        return None;
    }
    let (plane, on) = fit_table_plane(depth_mm, h, w, k, opts)?;
    let removed = filter_plane_instances(inst, &on, opts);
    Some(super::geometry::TablePlane { normal: plane.normal, d: plane.d, inliers: plane.inliers, points: plane.points, removed_instances: removed, options: *opts })
}

pub fn filter_plane_instances(inst: &mut AmodalInstances, on_plane: &BitMask, opts: &PlaneOptions) -> usize {
    let keep: Vec<bool> = inst
        .visible_masks
        .iter()
        .map(|v| {
            let n = v.count();
            n == 0 || (n - v.and_count(on_plane)) as f64 / n as f64 >= opts.min_off_plane
        })
        .collect();
    let before = inst.len();
    inst.retain(|i| keep[i]);
    before - inst.len()
}

/// Angle (degrees) between two planes' normals (orientation ignored).
pub fn angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    let dot = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]).abs().min(1.0);
    dot.acos().to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_a_noisy_plane_with_outliers() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let (n, d) = ([0.0, -0.6, -0.8], 0.64); // faces the camera, 0.64 m away
        let mut pts = Vec::new();
        for _ in 0..3000 {
            let (x, y) = (rng.gen_range(-0.3..0.3), rng.gen_range(-0.3..0.3));
            // Solve n·p + d = 0 for z, then add 1 mm noise.
            let z = -(d + n[0] * x + n[1] * y) / n[2] + rng.gen_range(-0.001..0.001);
            pts.push([x, y, z]);
        }
        for _ in 0..1500 {
            pts.push([rng.gen_range(-0.3..0.3), rng.gen_range(-0.3..0.3), rng.gen_range(0.3..0.7)]);
        }
        let p = fit_plane(&pts, &PlaneOptions { iterations: 50, ..Default::default() }).unwrap();
        assert!(angle_deg(p.normal, n) < 0.5, "{p:?}");
        assert!((p.d - d).abs() < 0.002, "{p:?}");
        assert_eq!(fit_plane(&pts, &PlaneOptions { iterations: 50, ..Default::default() }), Some(p), "seeded");
    }
}
