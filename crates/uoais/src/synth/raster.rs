//! Triangle coverage in fixed point with the top-left fill rule.
//!
//! Vertices are snapped to 1/256 pixel and the edge functions are evaluated in exact integer
//! arithmetic, so a pixel centre on an edge shared by two triangles is covered by exactly one of
//! them: closed meshes have no cracks and no double coverage, and the same triangle always
//! covers the same pixels whichever pass (scene, object alone) rasterises it.

use super::math::Vec3;

const SUB_BITS: u32 = 8;
const SUB: f64 = (1u32 << SUB_BITS) as f64;
/// Beyond this many pixels from the origin the i64 edge products could overflow (2^29 fixed-point
/// units per coordinate keeps every product below 2^62).
/// Near-plane clipping keeps every scene well inside it.
const GUARD_PX: f64 = (1u64 << 21) as f64;

/// Calls `f(x, y)` for every pixel centre (x, y integer, OpenCV convention) inside the triangle
/// with screen coordinates `p` (either winding). Returns false if the triangle was skipped
/// because a vertex is not finite or beyond the guard band.
pub fn cover(p: [(f64, f64); 3], width: usize, height: usize, mut f: impl FnMut(usize, usize)) -> bool {
    if p.iter().any(|&(x, y)| !(x.abs() < GUARD_PX && y.abs() < GUARD_PX)) {
        return false;
    }
    let q = |(x, y): (f64, f64)| ((x * SUB).round() as i64, (y * SUB).round() as i64);
    let (mut a, mut b, c) = (q(p[0]), q(p[1]), q(p[2]));
    let area = edge(a, b, c);
    if area == 0 {
        return true;
    }
    if area < 0 {
        std::mem::swap(&mut a, &mut b);
    }
    let s = 1i64 << SUB_BITS;
    let xmin = a.0.min(b.0).min(c.0);
    let xmax = a.0.max(b.0).max(c.0);
    let ymin = a.1.min(b.1).min(c.1);
    let ymax = a.1.max(b.1).max(c.1);
    // Pixel range whose centres (multiples of `s`) fall inside the bounding box.
    let x0 = ceil_div(xmin, s).max(0);
    let x1 = floor_div(xmax, s).min(width as i64 - 1);
    let y0 = ceil_div(ymin, s).max(0);
    let y1 = floor_div(ymax, s).min(height as i64 - 1);
    if x0 > x1 || y0 > y1 {
        return true;
    }
    let edges = [Edge::new(b, c), Edge::new(c, a), Edge::new(a, b)];
    let start = (x0 * s, y0 * s);
    let mut row: [i64; 3] = [0; 3];
    for k in 0..3 {
        row[k] = edges[k].eval(start) - edges[k].bias;
    }
    for y in y0..=y1 {
        let mut w = row;
        for x in x0..=x1 {
            if (w[0] | w[1] | w[2]) >= 0 {
                f(x as usize, y as usize);
            }
            for k in 0..3 {
                w[k] += edges[k].step_x;
            }
        }
        for k in 0..3 {
            row[k] += edges[k].step_y;
        }
    }
    true
}

fn edge(a: (i64, i64), b: (i64, i64), p: (i64, i64)) -> i64 {
    (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0)
}

struct Edge {
    a: (i64, i64),
    b: (i64, i64),
    step_x: i64,
    step_y: i64,
    /// 0 for top and left edges (a pixel centre exactly on them is inside), 1 otherwise.
    bias: i64,
}

impl Edge {
    fn new(a: (i64, i64), b: (i64, i64)) -> Edge {
        let s = 1i64 << SUB_BITS;
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        // With positive area in y-down coordinates the interior is where edge() > 0: a top edge
        // runs in +x with dy = 0, a left edge runs upwards (dy < 0).
        let top_left = dy < 0 || (dy == 0 && dx > 0);
        Edge { a, b, step_x: -dy * s, step_y: dx * s, bias: if top_left { 0 } else { 1 } }
    }
    fn eval(&self, p: (i64, i64)) -> i64 {
        edge(self.a, self.b, p)
    }
}

fn floor_div(a: i64, b: i64) -> i64 {
    a.div_euclid(b)
}
fn ceil_div(a: i64, b: i64) -> i64 {
    -((-a).div_euclid(b))
}

/// Clips a camera-space triangle to z ≥ `near`; returns the clipped polygon (0, 3 or 4 vertices).
///
/// The intersection point of an edge is computed from its endpoints in a canonical order, so the
/// two triangles sharing a clipped edge get bit-identical new vertices (no cracks at the near plane).
pub fn clip_near(tri: [Vec3; 3], near: f64) -> Vec<Vec3> {
    if tri.iter().all(|p| p.z >= near) {
        return tri.to_vec();
    }
    let mut out = Vec::with_capacity(4);
    for i in 0..3 {
        let (a, b) = (tri[i], tri[(i + 1) % 3]);
        let (ain, bin) = (a.z >= near, b.z >= near);
        if ain {
            out.push(a);
        }
        if ain != bin {
            let (p, q) = if (a.x, a.y, a.z) < (b.x, b.y, b.z) { (a, b) } else { (b, a) };
            let t = (near - p.z) / (q.z - p.z);
            let mut m = p.lerp(q, t);
            m.z = near;
            out.push(m);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(p: [(f64, f64); 3], w: usize, h: usize) -> Vec<u8> {
        let mut m = vec![0u8; w * h];
        cover(p, w, h, |x, y| m[y * w + x] += 1);
        m
    }

    #[test]
    fn shared_edges_cover_each_pixel_once() {
        // A square split along its diagonal, with vertices exactly on pixel centres so many
        // centres lie on the edges: every centre inside the square's half-open extent is hit once.
        let (w, h) = (12, 10);
        let sq = [(1.0, 1.0), (9.0, 1.0), (9.0, 7.0), (1.0, 7.0)];
        let mut m = count([sq[0], sq[1], sq[2]], w, h);
        let n = count([sq[0], sq[2], sq[3]], w, h);
        for i in 0..m.len() {
            m[i] += n[i];
        }
        for y in 0..h {
            for x in 0..w {
                let inside = (1..9).contains(&x) && (1..7).contains(&y);
                assert_eq!(m[y * w + x], inside as u8, "pixel {x},{y}");
            }
        }
        // Winding does not matter.
        assert_eq!(count([sq[0], sq[1], sq[2]], w, h), count([sq[2], sq[1], sq[0]], w, h));
    }

    #[test]
    fn fan_around_a_point_has_no_cracks() {
        let (w, h) = (40, 40);
        let c = (19.3, 20.7);
        let ring: Vec<(f64, f64)> =
            (0..7).map(|k| {
                let a = std::f64::consts::TAU * k as f64 / 7.0;
                (a.cos() * 15.0 + 20.0, a.sin() * 15.0 + 20.0)
            })
            .collect();
        let mut total = vec![0u8; w * h];
        for k in 0..7 {
            let m = count([c, ring[k], ring[(k + 1) % 7]], w, h);
            for i in 0..total.len() {
                total[i] += m[i];
            }
        }
        assert!(total.iter().all(|&v| v <= 1), "double coverage");
        // Every pixel within the ring's inscribed circle (radius 15·cos(π/7) ≈ 13.5) is covered.
        for y in 0..h {
            for x in 0..w {
                let r = ((x as f64 - 20.0).powi(2) + (y as f64 - 20.0).powi(2)).sqrt();
                if r < 13.0 {
                    assert_eq!(total[y * w + x], 1, "crack at {x},{y}");
                }
            }
        }
    }
}
