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

/// Write an OBJ file through a temporary name.
pub fn write_obj(path: &Path, vertices: &[Vec3], faces: &[[u32; 3]], comment: &str) -> std::io::Result<()> {
    let tmp = path.with_extension("obj.tmp");
    std::fs::write(&tmp, to_obj(vertices, faces, comment))?;
    std::fs::rename(tmp, path)
}
