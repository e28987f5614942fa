//! Wavefront OBJ output of posed meshes (one file per frame).

use std::fmt::Write as _;
use std::path::Path;

use glam::Vec3;

/// OBJ text of a triangle mesh, metres.
pub fn to_obj(vertices: &[Vec3], faces: &[[u32; 3]], comment: &str) -> String {
    let mut s = String::with_capacity(vertices.len() * 32 + faces.len() * 24);
    let _ = writeln!(s, "# {comment}");
    for v in vertices {
        let _ = writeln!(s, "v {:.6} {:.6} {:.6}", v.x, v.y, v.z);
    }
    for f in faces {
        let _ = writeln!(s, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    s
}

/// OBJ text of a triangle mesh with texture coordinates per face corner (`uv` values, `uv_indices`
/// [3F]), metres; UVs with v up.
pub fn to_obj_uv(
    vertices: &[Vec3],
    faces: &[[u32; 3]],
    uv: &[glam::Vec2],
    uv_indices: &[u32],
    comment: &str,
) -> String {
    let mut s = String::with_capacity(vertices.len() * 32 + uv.len() * 24 + faces.len() * 40);
    let _ = writeln!(s, "# {comment}");
    for v in vertices {
        let _ = writeln!(s, "v {:.6} {:.6} {:.6}", v.x, v.y, v.z);
    }
    // Rust's shortest round-trip form: an f32 UV written and read back is the same number.
    for t in uv {
        let _ = writeln!(s, "vt {} {}", t.x, t.y);
    }
    for (f, t) in faces.iter().zip(uv_indices.chunks_exact(3)) {
        let _ = writeln!(
            s,
            "f {}/{} {}/{} {}/{}",
            f[0] + 1,
            t[0] + 1,
            f[1] + 1,
            t[1] + 1,
            f[2] + 1,
            t[2] + 1
        );
    }
    s
}

/// Write an OBJ file atomically (a temporary renamed into place once synced: drape_formats::atomic).
pub fn write_obj(
    path: &Path,
    vertices: &[Vec3],
    faces: &[[u32; 3]],
    comment: &str,
) -> Result<(), drape_formats::atomic::WriteError> {
    drape_formats::atomic::write_bytes(path, to_obj(vertices, faces, comment).as_bytes())
}
