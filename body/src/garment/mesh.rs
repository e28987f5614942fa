//! Triangle-mesh helpers garments need: area-weighted vertex normals, connectivity and manifold checks,
//! and OBJ reading with errors that name the file and line.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::Vec3;

/// [V] unit vertex normals, the area-weighted sum of the incident faces' normals (faces CCW from outside).
pub fn vertex_normals(vertices: &[Vec3], faces: &[[u32; 3]]) -> Vec<Vec3> {
    let mut n = vec![Vec3::ZERO; vertices.len()];
    for f in faces {
        let [a, b, c] = f.map(|i| vertices[i as usize]);
        // The cross product's length is twice the area: area weighting for free.
        let fnrm = (b - a).cross(c - a);
        for &i in f {
            n[i as usize] += fnrm;
        }
    }
    n.iter().map(|v| v.normalize_or_zero()).collect()
}

/// The faces' undirected edges `(a, b)` with `a < b`, each once, sorted.
pub fn unique_edges(faces: &[[u32; 3]]) -> Vec<(u32, u32)> {
    let mut e: Vec<(u32, u32)> = faces
        .iter()
        .flat_map(|f| [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])])
        .map(|(a, b)| (a.min(b), a.max(b)))
        .collect();
    e.sort_unstable();
    e.dedup();
    e
}

/// Connected components of the faces' vertices: [V] component id (`u32::MAX` for unused vertices) and the
/// number of components.
pub fn components(num_vertices: usize, faces: &[[u32; 3]]) -> (Vec<u32>, usize) {
    let mut parent: Vec<u32> = (0..num_vertices as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for f in faces {
        for k in 1..3 {
            let (a, b) = (find(&mut parent, f[0]), find(&mut parent, f[k]));
            if a != b {
                parent[a as usize] = b;
            }
        }
    }
    let mut used = vec![false; num_vertices];
    faces.iter().flatten().for_each(|&i| used[i as usize] = true);
    let mut id = vec![u32::MAX; num_vertices];
    let mut root_id = HashMap::new();
    for v in 0..num_vertices {
        if used[v] {
            let r = find(&mut parent, v as u32);
            let n = root_id.len() as u32;
            id[v] = *root_id.entry(r).or_insert(n);
        }
    }
    (id, root_id.len())
}

/// Why a mesh is not a usable garment surface.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshDefect {
    #[error("the mesh has no triangles")]
    Empty,
    #[error("face {face} has a vertex index out of range or repeats a vertex")]
    BadFace { face: usize },
    #[error("the mesh is disconnected: {components} separate pieces (a garment must be one piece)")]
    Disconnected { components: usize },
    #[error("the mesh is non-manifold: edge ({a}, {b}) is shared by {faces} faces (at most 2 allowed)")]
    NonManifoldEdge { a: u32, b: u32, faces: usize },
    #[error("vertex {vertex} is not finite")]
    NotFinite { vertex: usize },
}

/// Check that `faces` form one connected, edge-manifold surface over `vertices`.
pub fn check_surface(vertices: &[Vec3], faces: &[[u32; 3]]) -> Result<(), MeshDefect> {
    if faces.is_empty() {
        return Err(MeshDefect::Empty);
    }
    if let Some(v) = vertices.iter().position(|p| !p.is_finite()) {
        return Err(MeshDefect::NotFinite { vertex: v });
    }
    let nv = vertices.len() as u32;
    let mut edges: HashMap<(u32, u32), usize> = HashMap::with_capacity(faces.len() * 3);
    for (i, f) in faces.iter().enumerate() {
        if f.iter().any(|&x| x >= nv) || f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
            return Err(MeshDefect::BadFace { face: i });
        }
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    if let Some((&(a, b), &n)) = edges.iter().filter(|e| *e.1 > 2).min_by_key(|e| *e.0) {
        return Err(MeshDefect::NonManifoldEdge { a, b, faces: n });
    }
    let (_, n) = components(vertices.len(), faces);
    if n != 1 {
        return Err(MeshDefect::Disconnected { components: n });
    }
    Ok(())
}

#[derive(Debug, thiserror::Error)]
pub enum ObjError {
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: line {line}: {message}", path.display())]
    Parse {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

/// Texture coordinates per face corner, as an OBJ's `vt` and `f v/vt` give them (seams are corners of
/// one vertex with different UVs). Convention of OBJ and USD `st`: origin bottom left, v up.
#[derive(Clone, Debug, PartialEq)]
pub struct CornerUv {
    /// [T] the distinct UVs.
    pub values: Vec<glam::Vec2>,
    /// [3F] index into `values` of every face corner, face by face.
    pub indices: Vec<u32>,
}

/// An OBJ's triangles and, where every face corner has one, its texture coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjMesh {
    /// [V] vertices, metres as stored.
    pub vertices: Vec<Vec3>,
    /// [F] triangles (polygons fanned).
    pub faces: Vec<[u32; 3]>,
    /// `None` when the file has no `vt` or some face corner lacks one.
    pub uv: Option<CornerUv>,
}

/// Read an OBJ's vertices (metres as stored) and faces (polygons fanned into triangles).
pub fn read_obj(path: &Path) -> Result<(Vec<Vec3>, Vec<[u32; 3]>), ObjError> {
    let m = read_obj_mesh(path)?;
    Ok((m.vertices, m.faces))
}

/// [`read_obj`] with the texture coordinates.
pub fn read_obj_mesh(path: &Path) -> Result<ObjMesh, ObjError> {
    use drape_formats::limits::{MESH_BYTES, read_text_limited};
    let text = read_text_limited(path, "mesh OBJ", MESH_BYTES).map_err(|source| ObjError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_obj_mesh(path, &text)
}

pub fn parse_obj(path: &Path, text: &str) -> Result<(Vec<Vec3>, Vec<[u32; 3]>), ObjError> {
    let m = parse_obj_mesh(path, text)?;
    Ok((m.vertices, m.faces))
}

pub fn parse_obj_mesh(path: &Path, text: &str) -> Result<ObjMesh, ObjError> {
    let err = |line: usize, message: String| ObjError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    // OBJ indices are 1-based; negative ones count back from the last element read.
    let resolve = |i: i64, n: usize| -> Option<u32> {
        let idx = if i < 0 { n as i64 + i } else { i - 1 };
        (idx >= 0 && idx < n as i64).then_some(idx as u32)
    };
    let (mut v, mut f) = (Vec::new(), Vec::new());
    let (mut vt, mut ft) = (Vec::new(), Vec::new());
    let mut all_corners_have_uv = true;
    for (ln, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it.take(3).filter_map(|s| s.parse().ok()).collect();
                if c.len() != 3 {
                    return Err(err(ln + 1, "a vertex needs three numbers".into()));
                }
                v.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("vt") => {
                let c: Vec<f32> = it.take(2).filter_map(|s| s.parse().ok()).collect();
                if c.len() != 2 || !c.iter().all(|x| x.is_finite()) {
                    return Err(err(ln + 1, "a texture coordinate needs two finite numbers".into()));
                }
                vt.push(glam::Vec2::new(c[0], c[1]));
            }
            Some("f") => {
                let mut poly = Vec::new();
                let mut tpoly = Vec::new();
                for s in it {
                    let mut parts = s.split('/');
                    let i: i64 = parts
                        .next()
                        .and_then(|x| x.parse().ok())
                        .ok_or_else(|| err(ln + 1, format!("bad face index `{s}`")))?;
                    let idx = resolve(i, v.len()).ok_or_else(|| {
                        err(
                            ln + 1,
                            format!("face index {i} refers to no vertex ({} read so far)", v.len()),
                        )
                    })?;
                    poly.push(idx);
                    match parts.next().filter(|t| !t.is_empty()) {
                        Some(t) => {
                            let ti: i64 = t
                                .parse()
                                .map_err(|_| err(ln + 1, format!("bad texture index in `{s}`")))?;
                            let tidx = resolve(ti, vt.len()).ok_or_else(|| {
                                err(
                                    ln + 1,
                                    format!("texture index {ti} refers to no `vt` ({} read so far)", vt.len()),
                                )
                            })?;
                            tpoly.push(tidx);
                        }
                        None => all_corners_have_uv = false,
                    }
                }
                if poly.len() < 3 {
                    return Err(err(ln + 1, "a face needs at least three vertices".into()));
                }
                for k in 1..poly.len() - 1 {
                    f.push([poly[0], poly[k], poly[k + 1]]);
                    if tpoly.len() == poly.len() {
                        ft.extend([tpoly[0], tpoly[k], tpoly[k + 1]]);
                    }
                }
            }
            _ => {}
        }
    }
    let uv = (all_corners_have_uv && !vt.is_empty() && ft.len() == 3 * f.len()).then_some(CornerUv {
        values: vt,
        indices: ft,
    });
    Ok(ObjMesh {
        vertices: v,
        faces: f,
        uv,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> (Vec<Vec3>, Vec<[u32; 3]>) {
        (
            vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            vec![[0, 1, 2], [0, 2, 3]],
        )
    }

    #[test]
    fn normals_of_a_flat_quad_point_up_z() {
        let (v, f) = quad();
        assert!(vertex_normals(&v, &f).iter().all(|n| (*n - Vec3::Z).length() < 1e-6));
    }

    #[test]
    fn surface_checks() {
        let (mut v, mut f) = quad();
        check_surface(&v, &f).unwrap();
        // A third face on edge (0, 2): non-manifold.
        v.push(Vec3::new(0.5, 0.5, 1.0));
        f.push([0, 2, 4]);
        assert_eq!(
            check_surface(&v, &f),
            Err(MeshDefect::NonManifoldEdge { a: 0, b: 2, faces: 3 })
        );
        // A separate triangle: disconnected.
        let (mut v, mut f) = quad();
        v.extend([Vec3::splat(5.0), Vec3::new(6.0, 5.0, 5.0), Vec3::new(5.0, 6.0, 5.0)]);
        f.push([4, 5, 6]);
        assert_eq!(check_surface(&v, &f), Err(MeshDefect::Disconnected { components: 2 }));
        assert_eq!(check_surface(&v, &[]), Err(MeshDefect::Empty));
        assert_eq!(check_surface(&v, &[[0, 0, 1]]), Err(MeshDefect::BadFace { face: 0 }));
    }

    #[test]
    fn obj_parsing_and_errors() {
        let p = Path::new("g.obj");
        let (v, f) = parse_obj(p, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 -1\n").unwrap();
        assert_eq!((v.len(), f), (4, vec![[0, 1, 2], [0, 2, 3]]));
        let e = parse_obj(p, "v 0 0 0\nf 1 2 3\n").unwrap_err().to_string();
        assert!(e.contains("g.obj: line 2") && e.contains("refers to no vertex"), "{e}");
    }

    #[test]
    fn obj_texture_coordinates_follow_the_fanned_corners() {
        let p = Path::new("g.obj");
        let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 0.5\n\
                    f 1/1 2/2 3/3 4/-1\n";
        let m = parse_obj_mesh(p, text).unwrap();
        let uv = m.uv.unwrap();
        // The quad fans into (1 2 3) and (1 3 4); corner 4 uses the last vt (negative index).
        assert_eq!(uv.indices, vec![0, 1, 2, 0, 2, 4]);
        assert_eq!(uv.values[4], glam::Vec2::splat(0.5));
        // One corner without a UV: no UV set at all (a half-textured mesh is not a layout).
        let m = parse_obj_mesh(p, "v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nf 1/1 2/1 3\n").unwrap();
        assert_eq!(m.uv, None);
        let e = parse_obj_mesh(p, "v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nf 1/1 2/2 3/1\n").unwrap_err();
        assert!(e.to_string().contains("texture index 2 refers to no `vt`"), "{e}");
    }
}
