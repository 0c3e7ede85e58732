//! Per-instance 3-D from the depth image: camera intrinsics (`fx,fy,cx,cy` or a ROS
//! `CameraInfo` message as JSON), each instance's visible points back-projected into the camera
//! frame (x right, y down, z forward, metres), their centroid and extent, and the amodal/visible
//! area ratio (how much of the object is hidden: 1 = fully visible).

use crate::structures::{AmodalInstances, BitMask};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// `fx,fy,cx,cy`.
    pub fn parse(s: &str) -> Result<Intrinsics> {
        let v: Vec<f64> = s.split(',').map(|t| t.trim().parse::<f64>()).collect::<Result<_, _>>().with_context(|| format!("intrinsics {s:?}: expected fx,fy,cx,cy (numbers)"))?;
        if v.len() != 4 {
            bail!("intrinsics {s:?}: expected 4 numbers fx,fy,cx,cy, got {}", v.len());
        }
        Intrinsics { fx: v[0], fy: v[1], cx: v[2], cy: v[3] }.checked()
    }

    /// A ROS `sensor_msgs/CameraInfo` as JSON: the 3×3 row-major `K` (ROS 1) or `k` (ROS 2),
    /// fx = `K[0]`, fy = `K[4]`, cx = `K[2]`, cy = `K[5]`.
    pub fn from_camera_info(v: &serde_json::Value) -> Result<Intrinsics> {
        let k = v.get("K").or_else(|| v.get("k")).context("CameraInfo JSON has no K (or k) field")?;
        let k: Vec<f64> = serde_json::from_value(k.clone()).context("CameraInfo K must be 9 numbers")?;
        if k.len() != 9 {
            bail!("CameraInfo K has {} numbers, expected 9 (row-major 3x3)", k.len());
        }
        Intrinsics { fx: k[0], fy: k[4], cx: k[2], cy: k[5] }.checked()
    }

    /// `fx,fy,cx,cy`, or the path of a CameraInfo JSON file.
    pub fn from_arg(s: &str) -> Result<Intrinsics> {
        let p = std::path::Path::new(s);
        if p.is_file() {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{} is not JSON", p.display()))?;
            return Intrinsics::from_camera_info(&v).with_context(|| format!("{}", p.display()));
        }
        Intrinsics::parse(s)
    }

    fn checked(self) -> Result<Intrinsics> {
        if !(self.fx > 0.0 && self.fy > 0.0 && self.fx.is_finite() && self.fy.is_finite() && self.cx.is_finite() && self.cy.is_finite()) {
            bail!("intrinsics fx={} fy={} cx={} cy={}: focal lengths must be positive and finite", self.fx, self.fy, self.cx, self.cy);
        }
        Ok(self)
    }

    /// The camera-frame point (m) of pixel (x, y) at depth `z_m`.
    pub fn back_project(&self, x: f64, y: f64, z_m: f64) -> [f64; 3] {
        [(x - self.cx) * z_m / self.fx, (y - self.cy) * z_m / self.fy, z_m]
    }
}

/// 3-D description of one instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InstanceGeometry {
    /// Mean of the visible points (m, camera frame); `None` without valid depth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub centroid_m: Option<[f64; 3]>,
    /// Extent of the visible points per axis (m): the 2nd to 98th percentile range, robust to
    /// flying pixels at the mask's border.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extent_m: Option<[f64; 3]>,
    /// Visible pixels with valid depth.
    pub points: usize,
    /// |amodal| / |visible| (≥ 1 when the amodal mask holds the visible one; `None` when nothing
    /// is visible).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amodal_visible_ratio: Option<f64>,
}

/// The `geometry` section of a predictions file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneGeometry {
    pub intrinsics: Intrinsics,
    /// One per instance, in the file's order.
    pub instances: Vec<InstanceGeometry>,
    /// The RANSAC table plane, when the plane filter ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table_plane: Option<TablePlane>,
}

/// The fitted table plane and what the filter did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TablePlane {
    /// `normal · p + d = 0` (camera frame, m), `normal` unit length towards the camera.
    pub normal: [f64; 3],
    pub d: f64,
    /// Depth points within the distance threshold, of `points` valid ones.
    pub inliers: usize,
    pub points: usize,
    /// Instances dropped because their visible mask lies mostly on the plane.
    pub removed_instances: usize,
    pub options: super::plane::PlaneOptions,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// The visible points of a mask (m, camera frame).
pub fn mask_points(mask: &BitMask, depth_mm: &[f32], k: &Intrinsics) -> Vec<[f64; 3]> {
    let (_, w) = mask.size();
    mask.ones()
        .filter_map(|(y, x)| {
            let d = depth_mm.get(y * w + x).copied().unwrap_or(0.0);
            (d.is_finite() && d > 0.0).then(|| k.back_project(x as f64, y as f64, d as f64 / 1000.0))
        })
        .collect()
}

/// Geometry of a visible/amodal mask pair.
pub fn mask_geometry(visible: &BitMask, amodal: &BitMask, depth_mm: Option<&[f32]>, k: Option<&Intrinsics>) -> InstanceGeometry {
    let v = visible.count();
    let ratio = (v > 0).then(|| amodal.count() as f64 / v as f64);
    let pts = match (depth_mm, k) {
        (Some(d), Some(k)) if d.len() == visible.height() * visible.width() => mask_points(visible, d, k),
        _ => Vec::new(),
    };
    if pts.is_empty() {
        return InstanceGeometry { centroid_m: None, extent_m: None, points: 0, amodal_visible_ratio: ratio };
    }
    let n = pts.len() as f64;
    let mut c = [0.0; 3];
    for p in &pts {
        for a in 0..3 {
            c[a] += p[a] / n;
        }
    }
    let mut e = [0.0; 3];
    for a in 0..3 {
        let mut v: Vec<f64> = pts.iter().map(|p| p[a]).collect();
        v.sort_by(|x, y| x.total_cmp(y));
        e[a] = percentile(&v, 0.98) - percentile(&v, 0.02);
    }
    InstanceGeometry { centroid_m: Some(c), extent_m: Some(e), points: pts.len(), amodal_visible_ratio: ratio }
}

/// An ASCII PLY point cloud (`x y z` per vertex, metres) as bytes.
pub fn ply_bytes(points: &[[f64; 3]]) -> Vec<u8> {
    let mut s = format!("ply\nformat ascii 1.0\ncomment uoais instance points, camera frame, metres\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n", points.len());
    for p in points {
        s.push_str(&format!("{:.5} {:.5} {:.5}\n", p[0], p[1], p[2]));
    }
    s.into_bytes()
}

/// Geometry of every instance (depth in mm at the masks' size).
pub fn instance_geometry(inst: &AmodalInstances, depth_mm: Option<&[f32]>, k: Option<&Intrinsics>) -> Vec<InstanceGeometry> {
    (0..inst.len()).map(|i| mask_geometry(&inst.visible_masks[i], &inst.amodal_masks[i], depth_mm, k)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intrinsics_and_a_flat_square() {
        let k = Intrinsics::parse("500, 500, 10, 10").unwrap();
        assert!(Intrinsics::parse("1,2,3").is_err());
        assert!(Intrinsics::parse("0,1,2,3").is_err());
        let info = serde_json::json!({"height": 480, "width": 640, "K": [600.0, 0.0, 320.0, 0.0, 601.0, 240.0, 0.0, 0.0, 1.0]});
        assert_eq!(Intrinsics::from_camera_info(&info).unwrap(), Intrinsics { fx: 600.0, fy: 601.0, cx: 320.0, cy: 240.0 });
        let mut m = BitMask::new(21, 21);
        (5..16).for_each(|y| (5..16).for_each(|x| m.set(y, x, true)));
        let depth = vec![1000f32; 21 * 21];
        let g = mask_geometry(&m, &m, Some(&depth), Some(&k));
        let c = g.centroid_m.unwrap();
        assert!(c[0].abs() < 1e-12 && c[1].abs() < 1e-12 && (c[2] - 1.0).abs() < 1e-12);
        let e = g.extent_m.unwrap();
        assert!((e[0] - 0.02).abs() < 1e-9 && e[2].abs() < 1e-12, "{e:?}");
        assert_eq!(g.amodal_visible_ratio, Some(1.0));
    }
}
