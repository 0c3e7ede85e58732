//! Primitive shapes, built centred on the origin with z up (metres).
//!
//! Round shapes are surfaces of revolution ("lathe" of a profile) so sphere, capsule, cylinder,
//! cone and bottle-like shapes share one generator; extrusions triangulate their cap polygon by
//! ear clipping so non-convex outlines (stars, L shapes) work.

use super::math::{v3, Vec3};
use super::mesh::Mesh;
use std::f64::consts::{PI, TAU};

/// The kinds of shape the generator draws from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ShapeKind {
    Box,
    Cylinder,
    Sphere,
    Capsule,
    Torus,
    Cone,
    Extrusion,
    Bottle,
}

impl ShapeKind {
    pub const ALL: [ShapeKind; 8] = [
        ShapeKind::Box,
        ShapeKind::Cylinder,
        ShapeKind::Sphere,
        ShapeKind::Capsule,
        ShapeKind::Torus,
        ShapeKind::Cone,
        ShapeKind::Extrusion,
        ShapeKind::Bottle,
    ];
}

/// Box with edge lengths `s`.
pub fn cuboid(s: Vec3) -> Mesh {
    let h = s * 0.5;
    let mut m = Mesh::new();
    let c = |x: f64, y: f64, z: f64| v3(x * h.x, y * h.y, z * h.z);
    m.flat_polygon(&[c(-1., -1., 1.), c(1., -1., 1.), c(1., 1., 1.), c(-1., 1., 1.)], v3(0., 0., 1.));
    m.flat_polygon(&[c(-1., -1., -1.), c(-1., 1., -1.), c(1., 1., -1.), c(1., -1., -1.)], v3(0., 0., -1.));
    m.flat_polygon(&[c(1., -1., -1.), c(1., 1., -1.), c(1., 1., 1.), c(1., -1., 1.)], v3(1., 0., 0.));
    m.flat_polygon(&[c(-1., -1., -1.), c(-1., -1., 1.), c(-1., 1., 1.), c(-1., 1., -1.)], v3(-1., 0., 0.));
    m.flat_polygon(&[c(-1., 1., -1.), c(-1., 1., 1.), c(1., 1., 1.), c(1., 1., -1.)], v3(0., 1., 0.));
    m.flat_polygon(&[c(-1., -1., -1.), c(1., -1., -1.), c(1., -1., 1.), c(-1., -1., 1.)], v3(0., -1., 0.));
    m
}

/// Surface of revolution about z of the profile `(radius, z)` (bottom to top), `seg` segments
/// around. Ends with a non-zero radius get flat caps.
pub fn lathe(profile: &[(f64, f64)], seg: usize) -> Mesh {
    let mut m = Mesh::new();
    let n = profile.len();
    if n < 2 || seg < 3 {
        return m;
    }
    // Profile normals from the averaged tangents of the adjacent profile segments.
    let tangent = |i: usize, j: usize| {
        let (a, b) = (profile[i], profile[j]);
        let (dr, dz) = (b.0 - a.0, b.1 - a.1);
        let l = (dr * dr + dz * dz).sqrt().max(1e-12);
        (dr / l, dz / l)
    };
    let normals: Vec<(f64, f64)> = (0..n)
        .map(|i| {
            let t0 = if i > 0 { tangent(i - 1, i) } else { tangent(0, 1) };
            let t1 = if i + 1 < n { tangent(i, i + 1) } else { tangent(n - 2, n - 1) };
            let (dr, dz) = (t0.0 + t1.0, t0.1 + t1.1);
            let l = (dr * dr + dz * dz).sqrt().max(1e-12);
            (dz / l, -dr / l)
        })
        .collect();
    let base = m.positions.len() as u32;
    for (i, &(r, z)) in profile.iter().enumerate() {
        for k in 0..=seg {
            let a = TAU * (k % seg) as f64 / seg as f64;
            let (s, c) = a.sin_cos();
            let (nr, nz) = normals[i];
            m.vertex(v3(r * c, r * s, z), v3(nr * c, nr * s, nz));
        }
    }
    let row = (seg + 1) as u32;
    for i in 0..(n - 1) as u32 {
        for k in 0..seg as u32 {
            let a = base + i * row + k;
            let b = a + 1;
            let (c, d) = (a + row, b + row);
            m.triangle(a, b, d);
            m.triangle(a, d, c);
        }
    }
    for &(end, up) in &[(0usize, -1.0f64), (n - 1, 1.0)] {
        let (r, z) = profile[end];
        if r > 1e-9 {
            let ring: Vec<Vec3> = (0..seg)
                .map(|k| {
                    let a = up * TAU * k as f64 / seg as f64;
                    v3(r * a.cos(), r * a.sin(), z)
                })
                .collect();
            m.flat_polygon(&ring, v3(0.0, 0.0, up));
        }
    }
    m
}

pub fn cylinder(radius: f64, height: f64, seg: usize) -> Mesh {
    lathe(&[(radius, -height / 2.0), (radius, height / 2.0)], seg)
}

pub fn cone(radius: f64, height: f64, seg: usize) -> Mesh {
    lathe(&[(radius, -height / 2.0), (0.0, height / 2.0)], seg)
}

fn arc(profile: &mut Vec<(f64, f64)>, radius: f64, z0: f64, from: f64, to: f64, steps: usize) {
    for i in 0..=steps {
        let a = from + (to - from) * i as f64 / steps as f64;
        profile.push((radius * a.cos(), z0 + radius * a.sin()));
    }
}

pub fn sphere(radius: f64, seg: usize) -> Mesh {
    let mut p = Vec::new();
    arc(&mut p, radius, 0.0, -PI / 2.0, PI / 2.0, seg / 2);
    lathe(&p, seg)
}

/// Capsule of total length `length` (≥ 2·radius) along z.
pub fn capsule(radius: f64, length: f64, seg: usize) -> Mesh {
    let half = (length / 2.0 - radius).max(0.0);
    let mut p = Vec::new();
    arc(&mut p, radius, -half, -PI / 2.0, 0.0, seg / 4);
    arc(&mut p, radius, half, 0.0, PI / 2.0, seg / 4);
    lathe(&p, seg)
}

/// A bottle/vase: body, shoulder and neck of a surface of revolution.
pub fn bottle(radius: f64, height: f64, neck: f64, seg: usize) -> Mesh {
    let h = height;
    let p = [
        (radius * 0.9, -h / 2.0),
        (radius, -h / 2.0 + 0.05 * h),
        (radius, 0.15 * h),
        (radius * 0.7, 0.3 * h),
        (radius * neck, 0.38 * h),
        (radius * neck, h / 2.0),
    ];
    lathe(&p, seg)
}

/// Torus in the xy plane: ring radius `major`, tube radius `minor`.
pub fn torus(major: f64, minor: f64, seg_major: usize, seg_minor: usize) -> Mesh {
    let mut m = Mesh::new();
    for i in 0..=seg_major {
        let u = TAU * (i % seg_major) as f64 / seg_major as f64;
        let (su, cu) = u.sin_cos();
        for j in 0..=seg_minor {
            let w = TAU * (j % seg_minor) as f64 / seg_minor as f64;
            let (sw, cw) = w.sin_cos();
            let n = v3(cw * cu, cw * su, sw);
            m.vertex(v3((major + minor * cw) * cu, (major + minor * cw) * su, minor * sw), n);
        }
    }
    let row = (seg_minor + 1) as u32;
    for i in 0..seg_major as u32 {
        for j in 0..seg_minor as u32 {
            let a = i * row + j;
            let (b, c, d) = (a + 1, a + row, a + row + 1);
            m.triangle(a, c, d);
            m.triangle(a, d, b);
        }
    }
    m
}

/// Prism of the simple polygon `outline` (xy, metres) extruded over `height` along z.
pub fn extrusion(outline: &[(f64, f64)], height: f64) -> Mesh {
    let mut m = Mesh::new();
    let n = outline.len();
    if n < 3 {
        return m;
    }
    let ccw = signed_area(outline) > 0.0;
    let pts: Vec<(f64, f64)> = if ccw { outline.to_vec() } else { outline.iter().rev().copied().collect() };
    let (z0, z1) = (-height / 2.0, height / 2.0);
    for i in 0..n {
        let (a, b) = (pts[i], pts[(i + 1) % n]);
        let out = v3(b.1 - a.1, -(b.0 - a.0), 0.0);
        m.flat_polygon(&[v3(a.0, a.1, z0), v3(b.0, b.1, z0), v3(b.0, b.1, z1), v3(a.0, a.1, z1)], out);
    }
    let tris = ear_clip(&pts);
    for &(cap_z, nz) in &[(z1, 1.0), (z0, -1.0)] {
        let first = m.positions.len() as u32;
        for &(x, y) in &pts {
            m.vertex(v3(x, y, cap_z), v3(0.0, 0.0, nz));
        }
        for t in &tris {
            // The bottom cap is wound the other way so both caps face outwards.
            if nz > 0.0 {
                m.triangle(first + t[0], first + t[1], first + t[2]);
            } else {
                m.triangle(first + t[0], first + t[2], first + t[1]);
            }
        }
    }
    m
}

fn signed_area(p: &[(f64, f64)]) -> f64 {
    let n = p.len();
    (0..n).map(|i| p[i].0 * p[(i + 1) % n].1 - p[(i + 1) % n].0 * p[i].1).sum::<f64>() / 2.0
}

/// Ear-clipping triangulation of a counter-clockwise simple polygon.
pub fn ear_clip(p: &[(f64, f64)]) -> Vec<[u32; 3]> {
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
    let mut idx: Vec<usize> = (0..p.len()).collect();
    let mut out = Vec::new();
    let mut guard = 0;
    while idx.len() > 3 && guard < 10 * p.len() * p.len() {
        guard += 1;
        let n = idx.len();
        let mut clipped = false;
        for i in 0..n {
            let (ia, ib, ic) = (idx[(i + n - 1) % n], idx[i], idx[(i + 1) % n]);
            let (a, b, c) = (p[ia], p[ib], p[ic]);
            if cross(a, b, c) <= 1e-15 {
                continue; // reflex or degenerate corner
            }
            let inside = idx.iter().any(|&j| {
                j != ia && j != ib && j != ic && cross(a, b, p[j]) >= 0.0 && cross(b, c, p[j]) >= 0.0 && cross(c, a, p[j]) >= 0.0
            });
            if !inside {
                out.push([ia as u32, ib as u32, ic as u32]);
                idx.remove(i);
                clipped = true;
                break;
            }
        }
        if !clipped {
            break; // not simple: fall back to a fan for the rest
        }
    }
    for k in 1..idx.len().saturating_sub(1) {
        out.push([idx[0] as u32, idx[k] as u32, idx[k + 1] as u32]);
    }
    out
}

/// Star outline with `points` tips between radii `inner` and `outer`.
pub fn star_outline(points: usize, inner: f64, outer: f64) -> Vec<(f64, f64)> {
    (0..2 * points)
        .map(|i| {
            let r = if i % 2 == 0 { outer } else { inner };
            let a = PI * i as f64 / points as f64;
            (r * a.cos(), r * a.sin())
        })
        .collect()
}

/// Regular polygon outline.
pub fn ngon_outline(sides: usize, radius: f64) -> Vec<(f64, f64)> {
    (0..sides).map(|i| (radius * (TAU * i as f64 / sides as f64).cos(), radius * (TAU * i as f64 / sides as f64).sin())).collect()
}

/// L-shaped outline of overall size `w × d` with arm thickness fraction `t`.
pub fn l_outline(w: f64, d: f64, t: f64) -> Vec<(f64, f64)> {
    let (x0, y0) = (-w / 2.0, -d / 2.0);
    vec![(x0, y0), (x0 + w, y0), (x0 + w, y0 + d * t), (x0 + w * t, y0 + d * t), (x0 + w * t, y0 + d), (x0, y0 + d)]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn volume(m: &Mesh) -> f64 {
        m.triangles
            .iter()
            .map(|t| {
                let (a, b, c) = (m.positions[t[0] as usize], m.positions[t[1] as usize], m.positions[t[2] as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum::<f64>()
            .abs()
    }

    #[test]
    fn closed_primitives_have_the_expected_volume() {
        assert!((volume(&cuboid(v3(0.1, 0.2, 0.3))) - 0.006).abs() < 1e-12);
        let v = volume(&cylinder(0.05, 0.2, 64));
        assert!((v - PI * 0.05 * 0.05 * 0.2).abs() / v < 0.01);
        let v = volume(&sphere(0.1, 64));
        assert!((v - 4.0 / 3.0 * PI * 1e-3).abs() / v < 0.01);
        let v = volume(&torus(0.1, 0.02, 64, 32));
        assert!((v - 2.0 * PI * PI * 0.1 * 0.0004).abs() / v < 0.02);
        // L shape: 2 arms of a 0.1 square with t = 0.5 → 3/4 of the square, extruded by 0.1.
        let v = volume(&extrusion(&l_outline(0.1, 0.1, 0.5), 0.1));
        assert!((v - 0.00075).abs() < 1e-12, "{v}");
        assert_eq!(ear_clip(&star_outline(5, 0.5, 1.0)).len(), 8);
    }
}
