//! Broken OBJ / PLY meshes never panic: every error names the file.

mod common;
use common::mutants::*;

const OBJ: &str = "# cube\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
f 1 2 3 4\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

fn ply_binary() -> Vec<u8> {
    let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
    for v in [[0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.5]] {
        v.iter().for_each(|c| b.extend_from_slice(&c.to_le_bytes()));
    }
    for f in [[0i32, 1, 2], [0, 2, 3]] {
        b.push(3);
        f.iter().for_each(|i| b.extend_from_slice(&i.to_le_bytes()));
    }
    b
}

#[test]
fn meshes_broken() {
    use uoais::synth::mesh_io::load_mesh;
    use uoais::synth::shapes::UserMesh;
    let tmp = tempfile::tempdir().unwrap();
    let mut p = Panics::default();
    let ply_ascii = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0.5\n3 0 1 2\n3 0 2 3\n";
    let mut cases: Vec<(String, &str, Vec<u8>)> = Vec::new();
    for (name, ext, bytes, seed) in [("obj", "obj", OBJ.as_bytes().to_vec(), 16u64), ("ply ascii", "ply", ply_ascii.as_bytes().to_vec(), 17), ("ply binary", "ply", ply_binary(), 18)] {
        for (l, b) in byte_mutants(&bytes, 30, 120, seed) {
            cases.push((format!("{name} {l}"), ext, b));
        }
    }
    let handmade: [(&str, &str, String); 12] = [
        ("obj index beyond the vertices", "obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n".into()),
        ("obj negative index before the first vertex", "obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n".into()),
        ("obj huge index", "obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999\n".into()),
        ("obj i64::MIN index", "obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -9223372036854775808\n".into()),
        ("obj NaN vertex", "obj", "v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".into()),
        ("obj huge coordinates", "obj", "v 0 0 -1e200\nv 1e200 0 0\nv 0 1e200 0\nf 1 2 3\n".into()),
        ("obj degenerate (all one point)", "obj", "v 1 1 1\nv 1 1 1\nv 1 1 1\nf 1 2 3\n".into()),
        ("obj no faces", "obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n".into()),
        ("ply huge vertex count", "ply", ply_ascii.replace("element vertex 4", "element vertex 18446744073709551615")),
        ("ply huge count of an element without properties", "ply", ply_ascii.replace("element face 2", "element junk 18446744073709551615\nelement face 2")),
        ("ply list length 1e9", "ply", ply_ascii.replace("3 0 2 3", "1000000000 0 2 3")),
        ("ply face index out of range", "ply", ply_ascii.replace("3 0 2 3", "3 0 2 9")),
    ];
    for (l, ext, s) in handmade {
        cases.push((l.to_string(), ext, s.into_bytes()));
    }
    for (label, ext, b) in cases {
        let f = write(tmp.path(), &format!("mesh.{ext}"), &b);
        let started = std::time::Instant::now();
        if let Some(m) = p.run(&label, Some(&f), || load_mesh(&f)) {
            if let Some(u) = p.run::<_, String>(&format!("{label} (normalise)"), None, || Ok(UserMesh::new("m".into(), &m))) {
                if let Some(u) = u {
                    if let Err(e) = u.mesh.validate() {
                        p.cases.push(format!("{label}: the normalised mesh is invalid: {e}"));
                    }
                    if u.mesh.normals.iter().any(|n| !(n.x.is_finite() && n.y.is_finite() && n.z.is_finite())) {
                        p.cases.push(format!("{label}: the normalised mesh has non-finite normals"));
                    }
                }
            }
        }
        if started.elapsed().as_secs_f64() > 1.0 {
            p.cases.push(format!("{label}: took {:.1} s", started.elapsed().as_secs_f64()));
        }
    }
    p.finish("meshes");
}
