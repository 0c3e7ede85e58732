//! Physics-free "drop and settle" on a height map.
//!
//! The workspace is a grid of cells holding the highest occupied z. An object (already rotated
//! into a resting pose and moved in x, y) is lowered until its lower envelope touches the height
//! map (dilated by one cell so neighbours sampled between cell centres cannot interpenetrate);
//! it then rests on the support or on other objects. A drop is refused when the object's centre
//! is not above its contact region (it would topple), when it leaves the workspace or when it
//! stacks too high. Space under overhangs counts as filled, which only makes it conservative.

use super::math::Vec3;
use super::mesh::Mesh;
use super::raster::cover;

pub struct HeightMap {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    h: Vec<f64>,
    floor: f64,
}

/// Gap (m) under which a cell of the object counts as touching what is below it.
const CONTACT_TOL: f64 = 0.004;

/// Where a dropped object came to rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drop {
    /// How far the mesh must be moved along z.
    pub dz: f64,
    /// Whether it rests (at least partly) on the support rather than only on other objects.
    pub on_support: bool,
}

impl HeightMap {
    /// A map over [x0, x1] × [y0, y1] at height `floor`.
    pub fn new(x0: f64, y0: f64, x1: f64, y1: f64, floor: f64, cell: f64) -> HeightMap {
        let nx = ((x1 - x0) / cell).floor().max(1.0) as usize;
        let ny = ((y1 - y0) / cell).floor().max(1.0) as usize;
        HeightMap { x0, y0, cell, nx, ny, h: vec![floor; nx * ny], floor }
    }

    /// Height at world (x, y) (the floor outside the map).
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        let (i, j) = (((x - self.x0) / self.cell).round(), ((y - self.y0) / self.cell).round());
        if i < 0.0 || j < 0.0 || i as usize >= self.nx || j as usize >= self.ny {
            return self.floor;
        }
        self.h[j as usize * self.nx + i as usize]
    }

    /// Lowers `mesh` onto the map; on success records it and returns the z shift to apply.
    pub fn drop(&mut self, mesh: &Mesh, max_top: f64) -> Option<Drop> {
        let bb = mesh.aabb()?;
        let c = self.cell;
        // Cell window of the footprint, one cell of margin for the dilation.
        let i0 = ((bb.min.x - self.x0) / c).floor() as i64 - 1;
        let j0 = ((bb.min.y - self.y0) / c).floor() as i64 - 1;
        let i1 = ((bb.max.x - self.x0) / c).ceil() as i64 + 1;
        let j1 = ((bb.max.y - self.y0) / c).ceil() as i64 + 1;
        if i0 < 1 || j0 < 1 || i1 >= self.nx as i64 - 1 || j1 >= self.ny as i64 - 1 {
            return None;
        }
        let (wx, wy) = ((i1 - i0 + 1) as usize, (j1 - j0 + 1) as usize);
        let mut bottom = vec![f64::INFINITY; wx * wy];
        let mut top = vec![f64::NEG_INFINITY; wx * wy];
        let to_cell = |p: Vec3| ((p.x - self.x0) / c - i0 as f64, (p.y - self.y0) / c - j0 as f64);
        for t in &mesh.triangles {
            let q = t.map(|i| mesh.positions[i as usize]);
            let n = (q[1] - q[0]).cross(q[2] - q[0]);
            if n.z.abs() < 1e-15 {
                continue;
            }
            let (x0, y0) = (self.x0 + i0 as f64 * c, self.y0 + j0 as f64 * c);
            cover(q.map(to_cell), wx, wy, |i, j| {
                let (x, y) = (x0 + i as f64 * c, y0 + j as f64 * c);
                let z = q[0].z - (n.x * (x - q[0].x) + n.y * (y - q[0].y)) / n.z;
                let k = j * wx + i;
                bottom[k] = bottom[k].min(z);
                top[k] = top[k].max(z);
            });
        }
        // Vertices too: thin parts may fall between cell centres.
        for &p in &mesh.positions {
            let (u, v) = to_cell(p);
            let (i, j) = (u.round() as usize, v.round() as usize);
            if i < wx && j < wy {
                let k = j * wx + i;
                bottom[k] = bottom[k].min(p.z);
                top[k] = top[k].max(p.z);
            }
        }
        let below = |i: usize, j: usize| {
            let (gi, gj) = (i as i64 + i0, j as i64 + j0);
            let mut m = f64::NEG_INFINITY;
            for dj in -1..=1 {
                for di in -1..=1 {
                    m = m.max(self.h[(gj + dj) as usize * self.nx + (gi + di) as usize]);
                }
            }
            m
        };
        let mut dz = f64::NEG_INFINITY;
        let under: Vec<f64> = (0..wx * wy).map(|k| if bottom[k].is_finite() { below(k % wx, k / wx) } else { 0.0 }).collect();
        for k in 0..wx * wy {
            if bottom[k].is_finite() {
                dz = dz.max(under[k] - bottom[k]);
            }
        }
        if !dz.is_finite() {
            return None;
        }
        // Contact region and whether the centre is above it.
        let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
        let mut on_support = false;
        for k in 0..wx * wy {
            if bottom[k].is_finite() && bottom[k] + dz - under[k] < CONTACT_TOL {
                let (x, y) = ((k % wx) as f64, (k / wx) as f64);
                lo = (lo.0.min(x), lo.1.min(y));
                hi = (hi.0.max(x), hi.1.max(y));
                on_support |= under[k] <= self.floor + 1e-9;
            }
        }
        let n = mesh.positions.len() as f64;
        let centre = mesh.positions.iter().fold(Vec3::default(), |a, &p| a + p) * (1.0 / n);
        let (cu, cv) = to_cell(centre);
        if cu < lo.0 - 1.0 || cu > hi.0 + 1.0 || cv < lo.1 - 1.0 || cv > hi.1 + 1.0 {
            return None;
        }
        if bb.max.z + dz > max_top {
            return None;
        }
        for (k, &t) in top.iter().enumerate() {
            if t.is_finite() {
                let (gi, gj) = ((k % wx) as i64 + i0, (k / wx) as i64 + j0);
                let h = &mut self.h[gj as usize * self.nx + gi as usize];
                *h = h.max(t + dz);
            }
        }
        Some(Drop { dz, on_support })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::math::{v3, Mat3, Pose};
    use crate::synth::primitives::{cuboid, sphere};

    fn at(m: &Mesh, x: f64, y: f64, z: f64) -> Mesh {
        m.transformed(&Pose::new(Mat3::IDENTITY, v3(x, y, z)))
    }

    #[test]
    fn boxes_stack_and_balls_do_not_balance_on_edges() {
        let mut hm = HeightMap::new(-0.3, -0.3, 0.3, 0.3, 0.0, 0.002);
        let b = cuboid(v3(0.1, 0.1, 0.05));
        let d = hm.drop(&at(&b, 0.0, 0.0, 1.0), 1.0).unwrap();
        assert!((d.dz + 1.0 - 0.025).abs() < 1e-9 && d.on_support, "{d:?}");
        // Same footprint again: lands on the first box's top (z = 0.05), one dilation cell aside.
        let d2 = hm.drop(&at(&b, 0.01, 0.0, 1.0), 1.0).unwrap();
        assert!((d2.dz + 1.0 - 0.075).abs() < 1e-9 && !d2.on_support, "{d2:?}");
        // A ball whose centre is beyond the stack's edge would roll off: refused.
        let s = sphere(0.03, 24);
        assert!(hm.drop(&at(&s, 0.09, 0.0, 1.0), 1.0).is_none());
        // Outside the map: refused.
        assert!(hm.drop(&at(&b, 0.28, 0.0, 1.0), 1.0).is_none());
        // Too high: refused.
        assert!(hm.drop(&at(&b, 0.0, 0.0, 1.0), 0.1).is_none());
        assert!((hm.height_at(0.0, 0.0) - 0.1).abs() < 1e-9);
    }
}
