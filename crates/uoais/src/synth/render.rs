//! Software renderer: z-buffer rasterisation with exact perspective depth, deferred Lambertian
//! shading, and per-object silhouettes for amodal masks.
//!
//! Depth is not interpolated from the (snapped) vertices: each covered pixel intersects its ray
//! with the triangle's plane, z = d / (n · ray). That is exactly perspective-correct and equals
//! an independent ray cast, so tests can check depth against the geometry itself.

use super::camera::Camera;
use super::material::Rgb;
use super::math::Vec3;
use super::raster::{clip_near, cover};
use super::scene::{Scene, SceneObject};
use super::shadow::ShadowMap;

/// Id-buffer value where no surface is seen.
pub const ID_NONE: u16 = 0;
/// Id-buffer value of the table / bin.
pub const ID_SUPPORT: u16 = 1;
/// Camera-space near plane (m): geometry closer than this is clipped.
pub const NEAR: f64 = 0.02;

/// Id-buffer value of scene object `k`.
pub fn object_id(k: usize) -> u16 {
    (k + 2) as u16
}

/// Object index of an id-buffer value, if it is an object.
pub fn id_object(id: u16) -> Option<usize> {
    (id >= 2).then(|| id as usize - 2)
}

/// The noiseless output of one render: what annotations and tests are computed from.
#[derive(Debug, Clone)]
pub struct Render {
    pub width: usize,
    pub height: usize,
    /// Camera-frame z (m) of the nearest surface per pixel, row-major; 0 where nothing is hit.
    pub depth: Vec<f32>,
    /// `ID_NONE`, `ID_SUPPORT` or `object_id(k)` per pixel.
    pub ids: Vec<u16>,
    /// RGB8, row-major H×W×3.
    pub colour: Vec<u8>,
}

/// Calls `f(x, y, z)` for every pixel centre the world triangle `w` covers, z = camera depth
/// there. Both the scene pass and the silhouette pass go through here, so they cover identical
/// pixel sets for the same triangle.
pub fn raster_world_triangle(cam: &Camera, w: [Vec3; 3], mut f: impl FnMut(usize, usize, f64)) {
    let k = &cam.intrinsics;
    let c = w.map(|p| cam.world_to_camera.apply(p));
    let n = (c[1] - c[0]).cross(c[2] - c[0]);
    let d = n.dot(c[0]);
    if d.abs() < 1e-18 {
        return; // plane through the eye: seen edge-on, covers nothing
    }
    let a = n.x / k.fx;
    let b = n.y / k.fy;
    let cc = n.z - a * k.cx - b * k.cy;
    let poly = clip_near(c, NEAR);
    if poly.len() < 3 {
        return;
    }
    let s: Vec<(f64, f64)> = poly.iter().map(|&p| k.project(p)).collect();
    for i in 1..s.len() - 1 {
        cover([s[0], s[i], s[i + 1]], k.width, k.height, |x, y| {
            let den = a * x as f64 + b * y as f64 + cc;
            let z = d / den;
            if z.is_finite() && z > 0.0 {
                f(x, y, z);
            }
        });
    }
}

/// One triangle of the scene with everything shading needs.
struct Tri {
    w: [Vec3; 3],
    n: [Vec3; 3],
    surface: u32,
}

/// Z-buffer pass over `surfaces` (id, object): nearest depth, id and triangle per pixel.
struct GBuffer {
    depth: Vec<f64>,
    ids: Vec<u16>,
    tri: Vec<u32>,
    tris: Vec<Tri>,
}

fn gbuffer<'a>(cam: &Camera, surfaces: impl Iterator<Item = (u16, &'a SceneObject)>) -> GBuffer {
    let (w, h) = (cam.intrinsics.width, cam.intrinsics.height);
    let mut g = GBuffer { depth: vec![f64::INFINITY; w * h], ids: vec![ID_NONE; w * h], tri: vec![u32::MAX; w * h], tris: Vec::new() };
    for (surface, (id, obj)) in surfaces.enumerate() {
        let m = &obj.mesh;
        for t in &m.triangles {
            let idx = t.map(|i| i as usize);
            let ti = g.tris.len() as u32;
            let wv = idx.map(|i| m.positions[i]);
            g.tris.push(Tri { w: wv, n: idx.map(|i| m.normals[i]), surface: surface as u32 });
            let (depth, ids, tri) = (&mut g.depth, &mut g.ids, &mut g.tri);
            raster_world_triangle(cam, wv, |x, y, z| {
                let p = y * w + x;
                if z < depth[p] {
                    depth[p] = z;
                    ids[p] = id;
                    tri[p] = ti;
                }
            });
        }
    }
    g
}

fn all_surfaces(scene: &Scene) -> impl Iterator<Item = (u16, &SceneObject)> {
    scene.support.iter().map(|s| (ID_SUPPORT, s)).chain(scene.objects.iter().enumerate().map(|(k, o)| (object_id(k), o)))
}

/// Renders the scene: exact depth, id map and shaded colour.
pub fn render(scene: &Scene, cam: &Camera) -> Render {
    let (w, h) = (cam.intrinsics.width, cam.intrinsics.height);
    let g = gbuffer(cam, all_surfaces(scene));
    let materials: Vec<&SceneObject> = all_surfaces(scene).map(|(_, o)| o).collect();
    let shadow = scene.shadows.then(|| ShadowMap::build(scene));
    let to_world = cam.world_to_camera.inverse();
    let eye = to_world.translation;
    let mut colour = vec![0u8; w * h * 3];
    for y in 0..h {
        for x in 0..w {
            let p = y * w + x;
            let c = if g.tri[p] == u32::MAX {
                background(scene.background, y, h)
            } else {
                let t = &g.tris[g.tri[p] as usize];
                let pc = cam.intrinsics.ray(x as f64, y as f64) * g.depth[p];
                let pw = to_world.apply(pc);
                let mut n = interpolate_normal(t, pw);
                if n.dot(eye - pw) < 0.0 {
                    n = -n; // two-sided: user meshes need not be consistently wound
                }
                let albedo = materials[t.surface as usize].material.albedo(pw);
                let lit = shadow.as_ref().map_or(1.0, |s| s.light_fraction(pw));
                let l = &scene.light;
                let diffuse = l.diffuse * n.dot(l.direction).max(0.0) * lit;
                [0, 1, 2].map(|i| albedo[i] * l.colour[i] * (l.ambient + diffuse))
            };
            for i in 0..3 {
                colour[p * 3 + i] = (c[i].clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
            }
        }
    }
    let depth = g.depth.iter().map(|&z| if z.is_finite() { z as f32 } else { 0.0 }).collect();
    Render { width: w, height: h, depth, ids: g.ids, colour }
}

fn background(c: Rgb, y: usize, h: usize) -> Rgb {
    let t = 0.75 + 0.25 * (1.0 - y as f64 / h.max(1) as f64);
    c.map(|v| v * t)
}

fn interpolate_normal(t: &Tri, p: Vec3) -> Vec3 {
    let (v0, v1, v2) = (t.w[1] - t.w[0], t.w[2] - t.w[0], p - t.w[0]);
    let (d00, d01, d11) = (v0.dot(v0), v0.dot(v1), v1.dot(v1));
    let (d20, d21) = (v2.dot(v0), v2.dot(v1));
    let den = d00 * d11 - d01 * d01;
    if den.abs() < 1e-30 {
        return t.n[0];
    }
    let b1 = ((d11 * d20 - d01 * d21) / den).clamp(0.0, 1.0);
    let b2 = ((d00 * d21 - d01 * d20) / den).clamp(0.0, 1.0);
    let b0 = (1.0 - b1 - b2).max(0.0);
    let n = t.n[0] * b0 + t.n[1] * b1 + t.n[2] * b2;
    if n.norm() > 1e-12 {
        n.normalized()
    } else {
        (t.w[1] - t.w[0]).cross(t.w[2] - t.w[0]).normalized()
    }
}

/// Amodal silhouette of object `k`: every pixel its triangles cover, ignoring all other surfaces
/// (0/1 bytes, row-major).
pub fn silhouette(scene: &Scene, cam: &Camera, k: usize) -> Vec<u8> {
    let (w, h) = (cam.intrinsics.width, cam.intrinsics.height);
    let mut mask = vec![0u8; w * h];
    let m = &scene.objects[k].mesh;
    for t in &m.triangles {
        let wv = t.map(|i| m.positions[i as usize]);
        raster_world_triangle(cam, wv, |x, y, _| mask[y * w + x] = 1);
    }
    mask
}

/// Depth of object `k` rendered alone (0 where it is not seen); for checking the scene depth.
pub fn depth_alone(scene: &Scene, cam: &Camera, k: usize) -> Vec<f32> {
    let g = gbuffer(cam, std::iter::once((object_id(k), &scene.objects[k])));
    g.depth.iter().map(|&z| if z.is_finite() { z as f32 } else { 0.0 }).collect()
}
