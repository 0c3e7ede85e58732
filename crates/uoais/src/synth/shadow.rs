//! Shadow map for the directional light: an orthographic depth image seen from the light,
//! looked up with a 3×3 percentage-closer filter for soft edges.

use super::math::{v3, Mat3, Vec3};
use super::raster::cover;
use super::scene::Scene;

pub struct ShadowMap {
    /// World → light frame (x, y across the beam, z along it).
    rot: Mat3,
    x0: f64,
    y0: f64,
    texel: f64,
    nx: usize,
    ny: usize,
    depth: Vec<f64>,
}

const MAX_TEXELS: usize = 1024;
/// Depth bias (m) against self-shadowing, plus a slope allowance of a few texels for the 3×3 filter.
const BIAS: f64 = 0.002;
const SLOPE_TEXELS: f64 = 2.5;

impl ShadowMap {
    pub fn build(scene: &Scene) -> ShadowMap {
        let f = -scene.light.direction.normalized();
        let mut r = f.cross(v3(0.0, 0.0, 1.0));
        if r.norm() < 1e-9 {
            r = v3(1.0, 0.0, 0.0);
        }
        let r = r.normalized();
        let rot = Mat3::from_rows(r, f.cross(r), f);
        let casters: Vec<_> = scene.support.iter().chain(scene.objects.iter()).filter(|o| o.casts_shadow).collect();
        let (mut lo, mut hi) = (v3(f64::INFINITY, f64::INFINITY, 0.0), v3(f64::NEG_INFINITY, f64::NEG_INFINITY, 0.0));
        for o in &casters {
            for &p in &o.mesh.positions {
                let q = rot.mul_vec(p);
                lo = lo.min(q);
                hi = hi.max(q);
            }
        }
        if !(lo.x.is_finite() && hi.x.is_finite()) {
            return ShadowMap { rot, x0: 0.0, y0: 0.0, texel: 1.0, nx: 0, ny: 0, depth: Vec::new() };
        }
        let margin = 0.01;
        let (x0, y0) = (lo.x - margin, lo.y - margin);
        let extent = (hi.x - lo.x).max(hi.y - lo.y) + 2.0 * margin;
        let texel = (extent / MAX_TEXELS as f64).max(0.0015);
        let nx = (((hi.x + margin - x0) / texel).ceil() as usize + 1).min(MAX_TEXELS + 2);
        let ny = (((hi.y + margin - y0) / texel).ceil() as usize + 1).min(MAX_TEXELS + 2);
        let mut depth = vec![f64::INFINITY; nx * ny];
        for o in &casters {
            let m = &o.mesh;
            for t in &m.triangles {
                let q = t.map(|i| rot.mul_vec(m.positions[i as usize]));
                let n = (q[1] - q[0]).cross(q[2] - q[0]);
                if n.z.abs() < 1e-15 {
                    continue;
                }
                let s = q.map(|p| ((p.x - x0) / texel, (p.y - y0) / texel));
                cover(s, nx, ny, |i, j| {
                    let (x, y) = (x0 + i as f64 * texel, y0 + j as f64 * texel);
                    let z = q[0].z - (n.x * (x - q[0].x) + n.y * (y - q[0].y)) / n.z;
                    let d = &mut depth[j * nx + i];
                    if z < *d {
                        *d = z;
                    }
                });
            }
        }
        ShadowMap { rot, x0, y0, texel, nx, ny, depth }
    }

    /// Fraction (0..1) of the light reaching world point `p`.
    pub fn light_fraction(&self, p: Vec3) -> f64 {
        let q = self.rot.mul_vec(p);
        let (fi, fj) = ((q.x - self.x0) / self.texel, (q.y - self.y0) / self.texel);
        let (ci, cj) = (fi.round() as i64, fj.round() as i64);
        let bias = BIAS + SLOPE_TEXELS * self.texel;
        let mut lit = 0;
        for dj in -1..=1 {
            for di in -1..=1 {
                let (i, j) = (ci + di, cj + dj);
                let blocked = i >= 0
                    && j >= 0
                    && (i as usize) < self.nx
                    && (j as usize) < self.ny
                    && self.depth[j as usize * self.nx + i as usize] + bias < q.z;
                lit += (!blocked) as u32;
            }
        }
        lit as f64 / 9.0
    }
}
