//! Readers for user meshes: Wavefront OBJ and PLY (ascii, binary little/big endian).
//!
//! Only geometry is read (vertex positions, polygon faces, fan-triangulated); normals are
//! recomputed from the faces so files without normals work the same as files with them.

use super::math::{v3, Vec3};
use super::mesh::Mesh;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// Reads `.obj` or `.ply` by extension.
pub fn load_mesh(path: &Path) -> Result<Mesh> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read mesh {}", path.display()))?;
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let mesh = match ext.as_deref() {
        Some("obj") => parse_obj(&String::from_utf8_lossy(&bytes)),
        Some("ply") => parse_ply(&bytes),
        _ => bail!("{}: unknown mesh extension (expected .obj or .ply)", path.display()),
    }
    .with_context(|| format!("cannot parse mesh {}", path.display()))?;
    mesh.validate().map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(mesh)
}

/// The `.obj`/`.ply` files of a folder, sorted by name (so scene content does not depend on the
/// order the file system lists them in).
pub fn mesh_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("cannot list mesh folder {}", dir.display()))? {
        let p = e.with_context(|| format!("cannot list mesh folder {}", dir.display()))?.path();
        let ext = p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        if p.is_file() && matches!(ext.as_deref(), Some("obj") | Some("ply")) {
            out.push(p);
        }
    }
    out.sort();
    Ok(out)
}

fn finish(positions: Vec<Vec3>, faces: Vec<Vec<i64>>) -> Result<Mesh> {
    let n = positions.len() as i64;
    let mut m = Mesh { normals: vec![Vec3::default(); positions.len()], positions, triangles: Vec::new() };
    for (fi, f) in faces.iter().enumerate() {
        if f.len() < 3 {
            bail!("face {fi} has {} vertices (need at least 3)", f.len());
        }
        if let Some(&bad) = f.iter().find(|&&i| i < 0 || i >= n) {
            bail!("face {fi} refers to vertex {bad}, but there are {n} vertices");
        }
        for k in 1..f.len() - 1 {
            m.triangle(f[0] as u32, f[k] as u32, f[k + 1] as u32);
        }
    }
    m.recompute_normals();
    Ok(m)
}

pub fn parse_obj(text: &str) -> Result<Mesh> {
    let mut positions = Vec::new();
    let mut faces = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("");
        let mut tok = line.split_whitespace();
        match tok.next() {
            Some("v") => {
                let c: Vec<f64> = tok
                    .take(3)
                    .map(|t| t.parse::<f64>().with_context(|| format!("line {}: bad coordinate {t:?}", ln + 1)))
                    .collect::<Result<_>>()?;
                if c.len() != 3 {
                    bail!("line {}: vertex needs 3 coordinates", ln + 1);
                }
                positions.push(v3(c[0], c[1], c[2]));
            }
            Some("f") => {
                let mut f = Vec::new();
                for t in tok {
                    let first = t.split('/').next().unwrap_or("");
                    let i: i64 = first.parse().with_context(|| format!("line {}: bad face index {t:?}", ln + 1))?;
                    // OBJ indices are 1-based; negative ones count back from the latest vertex.
                    let i = match i {
                        0 => bail!("line {}: face index 0 (OBJ indices start at 1)", ln + 1),
                        i if i > 0 => i - 1,
                        i => positions.len() as i64 + i,
                    };
                    f.push(i);
                }
                faces.push(f);
            }
            _ => {}
        }
    }
    finish(positions, faces)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Format {
    Ascii,
    BinaryLe,
    BinaryBe,
}

#[derive(Debug, Clone)]
enum Prop {
    Scalar { name: String, ty: Scalar },
    List { name: String, count: Scalar, item: Scalar },
}

#[derive(Debug, Clone, Copy)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Result<Scalar> {
        Ok(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => bail!("unknown PLY property type {s:?}"),
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

struct Element {
    name: String,
    count: usize,
    props: Vec<Prop>,
}

/// Reads values one by one from the body of a PLY file.
struct Body<'a> {
    format: Format,
    bytes: &'a [u8],
    pos: usize,
}

impl Body<'_> {
    fn next(&mut self, ty: Scalar) -> Result<f64> {
        if self.format == Format::Ascii {
            while self.pos < self.bytes.len() && self.bytes[self.pos].is_ascii_whitespace() {
                self.pos += 1;
            }
            let start = self.pos;
            while self.pos < self.bytes.len() && !self.bytes[self.pos].is_ascii_whitespace() {
                self.pos += 1;
            }
            if start == self.pos {
                bail!("PLY body ends early");
            }
            let t = std::str::from_utf8(&self.bytes[start..self.pos]).context("PLY body is not text")?;
            return t.parse::<f64>().with_context(|| format!("bad PLY value {t:?}"));
        }
        let n = ty.size();
        let Some(raw) = self.bytes.get(self.pos..self.pos + n) else { bail!("PLY body ends early") };
        self.pos += n;
        let mut b = [0u8; 8];
        b[..n].copy_from_slice(raw);
        if self.format == Format::BinaryBe {
            b[..n].reverse();
        }
        Ok(match ty {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(b),
        })
    }
}

pub fn parse_ply(bytes: &[u8]) -> Result<Mesh> {
    let end_marker = b"end_header";
    let hdr_end = bytes
        .windows(end_marker.len())
        .position(|w| w == end_marker)
        .context("PLY header has no end_header line")?;
    let header = std::str::from_utf8(&bytes[..hdr_end]).context("PLY header is not text")?;
    let mut body_start = hdr_end + end_marker.len();
    // The header ends with "end_header\n" (or "\r\n").
    while body_start < bytes.len() && bytes[body_start] != b'\n' {
        body_start += 1;
    }
    body_start += 1;
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        bail!("not a PLY file (first line is not `ply`)");
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.as_slice() {
            ["format", f, _] => {
                format = Some(match *f {
                    "ascii" => Format::Ascii,
                    "binary_little_endian" => Format::BinaryLe,
                    "binary_big_endian" => Format::BinaryBe,
                    _ => bail!("unknown PLY format {f:?}"),
                })
            }
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count.parse().with_context(|| format!("bad element count {count:?}"))?,
                props: Vec::new(),
            }),
            ["property", "list", c, i, name] => elements
                .last_mut()
                .context("PLY property before any element")?
                .props
                .push(Prop::List { name: name.to_string(), count: Scalar::parse(c)?, item: Scalar::parse(i)? }),
            ["property", ty, name] => elements
                .last_mut()
                .context("PLY property before any element")?
                .props
                .push(Prop::Scalar { name: name.to_string(), ty: Scalar::parse(ty)? }),
            _ => {} // comment, obj_info, blank
        }
    }
    let format = format.context("PLY header has no format line")?;
    let mut body = Body { format, bytes, pos: body_start.min(bytes.len()) };
    let mut positions = Vec::new();
    let mut faces = Vec::new();
    for el in &elements {
        let xyz: Vec<Option<usize>> = ["x", "y", "z"]
            .iter()
            .map(|n| el.props.iter().position(|p| matches!(p, Prop::Scalar { name, .. } if name == n)))
            .collect();
        if el.name == "vertex" && xyz.iter().any(Option::is_none) {
            bail!("PLY vertex element lacks x, y or z");
        }
        if el.props.is_empty() {
            // Nothing to read per item: a huge count from a damaged header would only spin here.
            continue;
        }
        // Cap the pre-allocation: the count comes from an untrusted header.
        if el.name == "vertex" {
            positions.reserve(el.count.min(1 << 20));
        }
        for _ in 0..el.count {
            let mut p = [0.0f64; 3];
            let mut face = None;
            for (k, prop) in el.props.iter().enumerate() {
                match prop {
                    Prop::Scalar { ty, .. } => {
                        let v = body.next(*ty)?;
                        if let Some(axis) = xyz.iter().position(|&i| i == Some(k)) {
                            p[axis] = v;
                        }
                    }
                    Prop::List { name, count, item } => {
                        let n = body.next(*count)?;
                        if !(0.0..=1e6).contains(&n) {
                            bail!("PLY list length {n} out of range");
                        }
                        let vals: Vec<f64> = (0..n as usize).map(|_| body.next(*item)).collect::<Result<_>>()?;
                        if name == "vertex_indices" || name == "vertex_index" {
                            face = Some(vals.iter().map(|&v| v as i64).collect::<Vec<i64>>());
                        }
                    }
                }
            }
            if el.name == "vertex" {
                positions.push(v3(p[0], p[1], p[2]));
            } else if el.name == "face" {
                faces.push(face.context("PLY face element has no vertex_indices list")?);
            }
        }
    }
    finish(positions, faces)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obj_quads_and_negative_indices() {
        let m = parse_obj("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1/1 2//1 3 4\nf -4 -3 -2\n").unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
        assert!((m.normals[0].z - 1.0).abs() < 1e-12);
        assert!(parse_obj("v 0 0 0\nf 1 2 3\n").is_err());
        assert!(parse_obj("v 0 0\n").is_err());
    }

    #[test]
    fn ply_ascii_and_binary_agree() {
        let ascii = "ply\nformat ascii 1.0\ncomment x\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0 9\n1 0 0 9\n0 1 0 9\n3 0 1 2\n";
        let a = parse_ply(ascii.as_bytes()).unwrap();
        let mut bin = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n".to_vec();
        for p in [[0.0f64, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
            for c in p {
                bin.extend_from_slice(&c.to_le_bytes());
            }
        }
        bin.push(3);
        for i in [0u32, 1, 2] {
            bin.extend_from_slice(&i.to_le_bytes());
        }
        let b = parse_ply(&bin).unwrap();
        assert_eq!(a, b);
        assert!(parse_ply(&bin[..bin.len() - 2]).is_err());
        assert!(parse_ply(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n").is_err());
        // An element without properties and an absurd count is skipped, not iterated.
        let junk = ascii.replace("element face 1", "element junk 18446744073709551615\nelement face 1");
        assert_eq!(parse_ply(junk.as_bytes()).unwrap(), a);
    }
}
