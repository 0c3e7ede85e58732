//! What a synthetic scene is made of: support surfaces (table top or bin), the objects, a light.

use super::material::{Material, Rgb};
use super::math::{v3, Pose, Vec3};
use super::mesh::{Aabb, Mesh};
use super::primitives::cuboid;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SceneKind {
    /// Objects on a large table top.
    Table,
    /// Objects inside an open box standing on a table.
    Bin,
}

impl SceneKind {
    /// Folder name of the official UOAIS-Sim layout (`tabletop/…`, `bin/…`).
    pub fn folder(self) -> &'static str {
        match self {
            SceneKind::Table => "tabletop",
            SceneKind::Bin => "bin",
        }
    }
}

/// One rigid surface of the scene, its mesh already in world coordinates (metres, z up).
#[derive(Debug, Clone)]
pub struct SceneObject {
    pub mesh: Mesh,
    pub material: Material,
    /// Whether it is drawn into the shadow map (the table top only receives shadows).
    pub casts_shadow: bool,
    /// What it was made from, for logs and debugging ("box", "mesh:foo.obj", …).
    pub label: String,
}

/// A directional light plus ambient term (Lambertian shading).
#[derive(Debug, Clone, Copy)]
pub struct Light {
    /// Unit vector pointing towards the light.
    pub direction: Vec3,
    pub colour: Rgb,
    pub ambient: f64,
    pub diffuse: f64,
}

#[derive(Debug, Clone)]
pub struct Scene {
    pub kind: SceneKind,
    /// Table / bin parts: rendered and occluding, never annotated.
    pub support: Vec<SceneObject>,
    /// The annotated objects; object k has id `render::object_id(k)` in the id buffer.
    pub objects: Vec<SceneObject>,
    pub light: Light,
    pub shadows: bool,
    /// Colour of pixels no surface covers (depth 0 there, as a sensor out of range).
    pub background: Rgb,
    /// Where objects may be placed (the region the height map covers), z = support height.
    pub workspace: Aabb,
}

/// Geometry of the bin: inner size, wall height and thickness (metres).
#[derive(Debug, Clone, Copy)]
pub struct BinSize {
    pub inner_x: f64,
    pub inner_y: f64,
    pub wall_height: f64,
    pub wall: f64,
}

/// A table top (box) whose upper face is the plane z = `top`.
pub fn table(size_x: f64, size_y: f64, top: f64, material: Material) -> SceneObject {
    let thick = 0.04;
    let mesh = cuboid(v3(size_x, size_y, thick)).transformed(&Pose::new(super::math::Mat3::IDENTITY, v3(0.0, 0.0, top - thick / 2.0)));
    SceneObject { mesh, material, casts_shadow: false, label: "table".into() }
}

/// An open bin centred on the origin, floor top at z = 0, standing on a table at z = -floor.
pub fn bin(size: BinSize, material: Material) -> Vec<SceneObject> {
    let floor = 0.01;
    let (ix, iy, h, t) = (size.inner_x, size.inner_y, size.wall_height, size.wall);
    let place = |s: Vec3, c: Vec3| cuboid(s).transformed(&Pose::new(super::math::Mat3::IDENTITY, c));
    let mut parts = vec![SceneObject {
        mesh: place(v3(ix + 2.0 * t, iy + 2.0 * t, floor), v3(0.0, 0.0, -floor / 2.0)),
        material,
        casts_shadow: false,
        label: "bin floor".into(),
    }];
    let zc = (h - floor) / 2.0;
    let hz = h + floor;
    for (s, c) in [
        (v3(t, iy + 2.0 * t, hz), v3(ix / 2.0 + t / 2.0, 0.0, zc)),
        (v3(t, iy + 2.0 * t, hz), v3(-ix / 2.0 - t / 2.0, 0.0, zc)),
        (v3(ix, t, hz), v3(0.0, iy / 2.0 + t / 2.0, zc)),
        (v3(ix, t, hz), v3(0.0, -iy / 2.0 - t / 2.0, zc)),
    ] {
        parts.push(SceneObject { mesh: place(s, c), material, casts_shadow: true, label: "bin wall".into() });
    }
    parts
}
