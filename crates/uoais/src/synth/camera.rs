//! Pinhole camera (OpenCV convention: x right, y down, z forward; pixel (i, j) has its centre
//! at u = i, v = j).

use super::math::{v3, Mat3, Pose, Vec3};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub width: usize,
    pub height: usize,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// Focal length of a RealSense D435 colour stream at 640×480 (Azure Kinect NFOV is similar).
pub const D435_FX_640: f64 = 615.0;

impl Intrinsics {
    /// D435-like intrinsics scaled to `width × height` (the focal length scales with the width,
    /// so a 320×240 image sees the same field of view as a 640×480 one).
    pub fn d435(width: usize, height: usize) -> Intrinsics {
        Intrinsics::with_focal(width, height, D435_FX_640 * width as f64 / 640.0)
    }

    pub fn with_focal(width: usize, height: usize, f: f64) -> Intrinsics {
        Intrinsics { width, height, fx: f, fy: f, cx: (width as f64 - 1.0) / 2.0, cy: (height as f64 - 1.0) / 2.0 }
    }

    /// Pixel coordinates of a camera-frame point (z > 0).
    pub fn project(&self, p: Vec3) -> (f64, f64) {
        (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy)
    }

    /// Direction of the ray through pixel coordinates (u, v), scaled so its z is 1.
    pub fn ray(&self, u: f64, v: f64) -> Vec3 {
        v3((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub intrinsics: Intrinsics,
    pub world_to_camera: Pose,
}

impl Camera {
    /// Camera at `eye` looking at `target`, with world `up` pointing up in the image.
    pub fn look_at(intrinsics: Intrinsics, eye: Vec3, target: Vec3, up: Vec3) -> Camera {
        let f = (target - eye).normalized();
        let mut r = f.cross(up);
        if r.norm() < 1e-9 {
            r = f.cross(v3(1.0, 0.0, 0.0)); // looking straight along `up`
        }
        let r = r.normalized();
        let d = f.cross(r);
        let rot = Mat3::from_rows(r, d, f);
        Camera { intrinsics, world_to_camera: Pose::new(rot, -rot.mul_vec(eye)) }
    }

    pub fn eye(&self) -> Vec3 {
        self.world_to_camera.inverse().translation
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_projects_target_to_centre() {
        let k = Intrinsics::d435(640, 480);
        let cam = Camera::look_at(k, v3(0.3, -0.5, 0.7), v3(0.0, 0.0, 0.0), v3(0.0, 0.0, 1.0));
        let p = cam.world_to_camera.apply(v3(0.0, 0.0, 0.0));
        assert!(p.z > 0.0);
        let (u, v) = k.project(p);
        assert!((u - 319.5).abs() < 1e-9 && (v - 239.5).abs() < 1e-9);
        // A point above the target appears higher in the image (smaller v).
        let (_, v_up) = k.project(cam.world_to_camera.apply(v3(0.0, 0.0, 0.1)));
        assert!(v_up < v);
        assert!((cam.eye() - v3(0.3, -0.5, 0.7)).norm() < 1e-12);
    }
}
