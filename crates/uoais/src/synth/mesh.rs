//! Indexed triangle meshes with per-vertex normals (smooth shading; sharp edges duplicate vertices).

use super::math::{v3, Pose, Vec3};

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

/// Axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Aabb {
    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }
}

impl Mesh {
    pub fn new() -> Mesh {
        Mesh::default()
    }

    pub fn vertex(&mut self, p: Vec3, n: Vec3) -> u32 {
        self.positions.push(p);
        self.normals.push(n.normalized());
        (self.positions.len() - 1) as u32
    }

    pub fn triangle(&mut self, a: u32, b: u32, c: u32) {
        self.triangles.push([a, b, c]);
    }

    /// A planar polygon (convex, vertices in order) with one flat normal, fan-triangulated.
    pub fn flat_polygon(&mut self, pts: &[Vec3], n: Vec3) {
        let first = self.positions.len() as u32;
        for &p in pts {
            self.vertex(p, n);
        }
        for k in 1..pts.len().saturating_sub(1) as u32 {
            self.triangle(first, first + k, first + k + 1);
        }
    }

    pub fn append(&mut self, o: &Mesh) {
        let off = self.positions.len() as u32;
        self.positions.extend_from_slice(&o.positions);
        self.normals.extend_from_slice(&o.normals);
        self.triangles.extend(o.triangles.iter().map(|t| [t[0] + off, t[1] + off, t[2] + off]));
    }

    pub fn transformed(&self, pose: &Pose) -> Mesh {
        Mesh {
            positions: self.positions.iter().map(|&p| pose.apply(p)).collect(),
            normals: self.normals.iter().map(|&n| pose.apply_dir(n)).collect(),
            triangles: self.triangles.clone(),
        }
    }

    pub fn scaled(&self, s: Vec3) -> Mesh {
        let inv = v3(1.0 / s.x, 1.0 / s.y, 1.0 / s.z);
        Mesh {
            positions: self.positions.iter().map(|p| v3(p.x * s.x, p.y * s.y, p.z * s.z)).collect(),
            // Normals transform with the inverse transpose of the scale.
            normals: self.normals.iter().map(|n| v3(n.x * inv.x, n.y * inv.y, n.z * inv.z).normalized()).collect(),
            triangles: self.triangles.clone(),
        }
    }

    pub fn aabb(&self) -> Option<Aabb> {
        let first = *self.positions.first()?;
        let (mut min, mut max) = (first, first);
        for &p in &self.positions {
            min = min.min(p);
            max = max.max(p);
        }
        Some(Aabb { min, max })
    }

    /// Face normal (not normalised; length = twice the area) of triangle `t`.
    pub fn face_normal(&self, t: usize) -> Vec3 {
        let [a, b, c] = self.triangles[t];
        let (a, b, c) = (self.positions[a as usize], self.positions[b as usize], self.positions[c as usize]);
        (b - a).cross(c - a)
    }

    /// Replaces the normals by area-weighted averages of the adjacent face normals.
    pub fn recompute_normals(&mut self) {
        let mut acc = vec![Vec3::default(); self.positions.len()];
        for t in 0..self.triangles.len() {
            let n = self.face_normal(t);
            for &i in &self.triangles[t] {
                acc[i as usize] = acc[i as usize] + n;
            }
        }
        self.normals = acc.into_iter().map(Vec3::normalized).collect();
    }

    /// Checks index bounds and finite coordinates (user meshes are untrusted).
    pub fn validate(&self) -> Result<(), String> {
        if self.normals.len() != self.positions.len() {
            return Err(format!("{} normals for {} vertices", self.normals.len(), self.positions.len()));
        }
        if let Some(p) = self.positions.iter().position(|p| !p.is_finite()) {
            return Err(format!("vertex {p} has a non-finite coordinate"));
        }
        let n = self.positions.len() as u32;
        if let Some(t) = self.triangles.iter().position(|t| t.iter().any(|&i| i >= n)) {
            return Err(format!("triangle {t} refers to a vertex beyond the {n} vertices"));
        }
        if self.triangles.is_empty() {
            return Err("mesh has no triangles".into());
        }
        Ok(())
    }
}
