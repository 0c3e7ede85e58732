//! Random objects: a primitive (or a user mesh) with random size, in a resting pose.

use super::math::{v3, Mat3, Pose, Vec3};
use super::mesh::Mesh;
use super::primitives::*;
use rand::Rng;
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::sync::Arc;

/// A user mesh, centred and scaled so its largest bounding-box side is 1.
#[derive(Debug, Clone)]
pub struct UserMesh {
    pub name: String,
    pub mesh: Mesh,
}

impl UserMesh {
    pub fn new(name: String, mesh: &Mesh) -> Option<UserMesh> {
        let bb = mesh.aabb()?;
        let s = bb.size();
        let extent = s.x.max(s.y).max(s.z);
        if !(extent > 0.0 && extent.is_finite()) {
            return None;
        }
        let c = bb.center();
        let centred = mesh.transformed(&Pose::new(Mat3::IDENTITY, -c));
        let k = 1.0 / extent;
        let mut mesh = centred.scaled(v3(k, k, k));
        if mesh.normals.iter().any(|n| !n.is_finite()) {
            // Face normals of huge input coordinates overflow; at unit size they do not.
            mesh.recompute_normals();
        }
        Some(UserMesh { name, mesh })
    }
}

const SEG: usize = 32;

fn r(rng: &mut impl Rng, lo: f64, hi: f64) -> f64 {
    rng.gen_range(lo..hi)
}

/// Rotation laying a z-axis shape on its side.
fn on_side() -> Mat3 {
    Mat3::rot_x(FRAC_PI_2)
}

fn primitive(kind: ShapeKind, rng: &mut impl Rng) -> (Mesh, Mat3) {
    match kind {
        ShapeKind::Box => {
            let thin = rng.gen_bool(0.2);
            let z = if thin { r(rng, 0.012, 0.03) } else { r(rng, 0.03, 0.14) };
            (cuboid(v3(r(rng, 0.03, 0.16), r(rng, 0.03, 0.14), z)), Mat3::IDENTITY)
        }
        ShapeKind::Cylinder => {
            let m = cylinder(r(rng, 0.015, 0.05), r(rng, 0.03, 0.2), SEG);
            (m, if rng.gen_bool(0.6) { Mat3::IDENTITY } else { on_side() })
        }
        ShapeKind::Sphere => {
            let s = sphere(r(rng, 0.02, 0.05), SEG);
            // Occasionally an ellipsoid lying on its flat side.
            let m = if rng.gen_bool(0.3) { s.scaled(v3(r(rng, 1.0, 1.6), r(rng, 1.0, 1.4), r(rng, 0.6, 1.0))) } else { s };
            (m, Mat3::rotation(v3(r(rng, -1.0, 1.0), r(rng, -1.0, 1.0), 1.0), r(rng, 0.0, 0.3)))
        }
        ShapeKind::Capsule => {
            let rad = r(rng, 0.012, 0.035);
            let m = capsule(rad, r(rng, 3.0 * rad, 0.18), SEG);
            (m, if rng.gen_bool(0.8) { on_side() } else { Mat3::IDENTITY })
        }
        ShapeKind::Torus => {
            let major = r(rng, 0.025, 0.06);
            (torus(major, r(rng, 0.006, major * 0.45), SEG, 16), Mat3::IDENTITY)
        }
        ShapeKind::Cone => {
            let (rad, h) = (r(rng, 0.02, 0.05), r(rng, 0.04, 0.14));
            // Lying on a generator line: tilt by π/2 + atan(r / h) about x (see the test below).
            let rest = if rng.gen_bool(0.7) { Mat3::IDENTITY } else { Mat3::rot_x(FRAC_PI_2 + (rad / h).atan()) };
            (cone(rad, h, SEG), rest)
        }
        ShapeKind::Extrusion => {
            let size = r(rng, 0.04, 0.12);
            let outline = match rng.gen_range(0..3) {
                0 => star_outline(rng.gen_range(4..8), size * r(rng, 0.2, 0.35), size / 2.0),
                1 => ngon_outline(rng.gen_range(3..9), size / 2.0),
                _ => l_outline(size, size * r(rng, 0.6, 1.0), r(rng, 0.3, 0.55)),
            };
            let h = r(rng, 0.015, 0.08);
            (extrusion(&outline, h), if rng.gen_bool(0.85) { Mat3::IDENTITY } else { on_side() })
        }
        ShapeKind::Bottle => {
            let m = bottle(r(rng, 0.025, 0.045), r(rng, 0.1, 0.24), r(rng, 0.3, 0.5), SEG);
            (m, if rng.gen_bool(0.5) { Mat3::IDENTITY } else { on_side() })
        }
    }
}

/// Draw weights of the primitive kinds (boxes and cylinders are the most common household shapes).
fn random_kind(rng: &mut impl Rng) -> ShapeKind {
    const W: [(ShapeKind, u32); 8] = [
        (ShapeKind::Box, 22),
        (ShapeKind::Cylinder, 16),
        (ShapeKind::Sphere, 8),
        (ShapeKind::Capsule, 10),
        (ShapeKind::Torus, 8),
        (ShapeKind::Cone, 8),
        (ShapeKind::Extrusion, 16),
        (ShapeKind::Bottle, 12),
    ];
    let mut t = rng.gen_range(0..W.iter().map(|w| w.1).sum::<u32>());
    for (k, w) in W {
        if t < w {
            return k;
        }
        t -= w;
    }
    ShapeKind::Box
}

/// A random object centred on the origin in a resting orientation with random yaw, and a label.
pub fn random_object(rng: &mut impl Rng, meshes: &[Arc<UserMesh>], mesh_fraction: f64) -> (Mesh, String) {
    let (mesh, rest, label) = if !meshes.is_empty() && rng.gen_bool(if mesh_fraction.is_nan() { 0.0 } else { mesh_fraction.clamp(0.0, 1.0) }) {
        let um = &meshes[rng.gen_range(0..meshes.len())];
        let size = r(rng, 0.05, 0.18);
        // Any of the six axis directions up; unstable ones are refused by the drop.
        let rest = match rng.gen_range(0..6) {
            0 => Mat3::IDENTITY,
            1 => Mat3::rot_x(PI),
            2 => Mat3::rot_x(FRAC_PI_2),
            3 => Mat3::rot_x(-FRAC_PI_2),
            4 => Mat3::rot_y(FRAC_PI_2),
            _ => Mat3::rot_y(-FRAC_PI_2),
        };
        (um.mesh.scaled(v3(size, size, size)), rest, format!("mesh:{}", um.name))
    } else {
        let kind = random_kind(rng);
        let (m, rest) = primitive(kind, rng);
        (m, rest, format!("{kind:?}").to_lowercase())
    };
    let yaw = Mat3::rot_z(r(rng, 0.0, TAU));
    let oriented = mesh.transformed(&Pose::new(yaw.mul_mat(&rest), Vec3::default()));
    // Re-centre in x, y on the bounding box so placement ranges are symmetric.
    let c = oriented.aabb().map(|b| b.center()).unwrap_or_default();
    (oriented.transformed(&Pose::new(Mat3::IDENTITY, v3(-c.x, -c.y, -c.z))), label)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cone_on_its_side_has_a_horizontal_bottom_line() {
        let (rad, h) = (0.03, 0.1);
        let m = cone(rad, h, 64).transformed(&Pose::new(Mat3::rot_x(FRAC_PI_2 + (rad / h).atan()), Vec3::default()));
        let zmin = m.positions.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        // Apex (the only vertex on the axis at the top) and the lowest rim point share z_min.
        let apex = m.positions.iter().find(|p| p.x == 0.0 && p.norm() > 0.04).copied();
        let apex = apex.expect("apex vertex");
        assert!((apex.z - zmin).abs() < 1e-4, "apex z {} vs min {}", apex.z, zmin);
    }
}
