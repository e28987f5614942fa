//! glTF 2.0 / GLB static meshes: every triangle primitive the default scene reaches (all meshes'
//! nodes when there is no scene), each placed by its node's world transform and merged into one mesh.
//! glTF says metres and Y up; exporters do not always keep to it (a centimetre scene with a 0.01 root
//! scale is fine, one without is not), so the caller still checks the size.

use std::path::Path;

use glam::{Mat4, Vec2, Vec3};
use gltf::mesh::Mode;

use super::{MeshFileError, StaticMesh};
use crate::motion::gltf::{BufferError, load_buffers, parse_validated};

/// Read a `.gltf` (buffers beside it or in data URIs) or `.glb`.
pub fn read(path: &Path) -> Result<StaticMesh, MeshFileError> {
    let bytes = crate::limits::read_limited(path, "mesh file", crate::limits::MESH_BYTES).map_err(|source| {
        MeshFileError::Io {
            path: path.into(),
            source,
        }
    })?;
    parse(path, &bytes)
}

/// Parse glTF JSON or GLB bytes; `path` names errors and resolves relative buffer files.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<StaticMesh, MeshFileError> {
    let bad = |field: &'static str, message: String| MeshFileError::Invalid {
        path: path.into(),
        field,
        message,
    };
    // The accessors a primitive names must exist before the crate's readers touch them (they unwrap).
    let g = parse_validated(bytes).map_err(|(field, m)| bad(field, m))?;
    let doc = &g.document;
    let j = doc.as_json();
    let buffers = load_buffers(path, &g).map_err(|e| match e {
        BufferError::Invalid(m) => bad("buffers", m),
        BufferError::Io(path, source) => MeshFileError::Io { path, source },
    })?;
    // (node, world matrix) of every node with a mesh, walking the default scene (or every root).
    let mut placed: Vec<(gltf::Node, Mat4)> = Vec::new();
    let roots: Vec<gltf::Node> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(s) => s.nodes().collect(),
        None => {
            let mut child = vec![false; j.nodes.len()];
            doc.nodes()
                .flat_map(|n| n.children())
                .for_each(|c| child[c.index()] = true);
            doc.nodes().filter(|n| !child[n.index()]).collect()
        }
    };
    let mut stack: Vec<(gltf::Node, Mat4, usize)> = roots.into_iter().map(|n| (n, Mat4::IDENTITY, 0)).collect();
    while let Some((n, parent, depth)) = stack.pop() {
        // A cycle (invalid, but possible in a hand-made file) must not loop forever.
        if depth > j.nodes.len() {
            return Err(bad("nodes", "the node hierarchy has a cycle".into()));
        }
        let world = parent * Mat4::from_cols_array_2d(&n.transform().matrix());
        if n.mesh().is_some() {
            placed.push((n.clone(), world));
        }
        stack.extend(n.children().map(|c| (c, world, depth + 1)));
    }
    let mut out = StaticMesh {
        positions: vec![],
        triangles: vec![],
        uv: Some(vec![]),
    };
    let mut skipped = 0usize;
    for (node, world) in &placed {
        let mesh = node.mesh().expect("filtered above");
        for prim in mesh.primitives() {
            if prim.mode() != Mode::Triangles {
                skipped += 1;
                continue;
            }
            let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d[..]));
            let pos: Vec<Vec3> = reader
                .read_positions()
                .ok_or_else(|| bad("meshes", format!("mesh {}: a primitive has no POSITION", mesh.index())))?
                .map(|p| world.transform_point3(Vec3::from(p)))
                .collect();
            let base = out.positions.len() as u32;
            let tris: Vec<u32> = match reader.read_indices() {
                Some(ix) => ix.into_u32().collect(),
                None => (0..pos.len() as u32).collect(),
            };
            if !tris.len().is_multiple_of(3) {
                return Err(bad(
                    "meshes",
                    format!(
                        "mesh {}: {} indices is not a whole number of triangles",
                        mesh.index(),
                        tris.len()
                    ),
                ));
            }
            if let Some(&i) = tris.iter().find(|&&i| i as usize >= pos.len()) {
                return Err(bad(
                    "meshes",
                    format!(
                        "mesh {}: index {i} refers to no vertex ({} in the primitive)",
                        mesh.index(),
                        pos.len()
                    ),
                ));
            }
            // A node mirrored by a negative scale turns its triangles inside out: flip them back.
            let flip = world.determinant() < 0.0;
            out.triangles.extend(tris.chunks_exact(3).map(|t| {
                if flip {
                    [base + t[0], base + t[2], base + t[1]]
                } else {
                    [base + t[0], base + t[1], base + t[2]]
                }
            }));
            match (reader.read_tex_coords(0), &mut out.uv) {
                // glTF's texture origin is the top left; OBJ's and USD's the bottom left.
                (Some(tc), Some(uv)) => uv.extend(tc.into_f32().map(|[u, v]| Vec2::new(u, 1.0 - v))),
                _ => out.uv = None,
            }
            out.positions.extend(pos);
            if let Some(uv) = &out.uv
                && uv.len() != out.positions.len()
            {
                out.uv = None;
            }
        }
    }
    if out.triangles.is_empty() {
        let why = if skipped > 0 {
            format!("{skipped} primitive(s), none of them triangles (points or lines are not a surface)")
        } else {
            "no mesh in the scene".into()
        };
        return Err(bad("meshes", why));
    }
    if let Some(i) = out.positions.iter().position(|p| !p.is_finite()) {
        return Err(bad("meshes", format!("vertex {i} is not finite")));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A GLB by hand (the spec's layout, independent of the gltf crate's writer): one node scaled by
    /// `scale` holding a quad of two triangles with UVs.
    fn glb(scale: f32, with_indices: bool) -> Vec<u8> {
        let (json, bin) = glb_parts(scale, with_indices);
        chunked(&json, &bin)
    }

    /// The JSON and the binary chunk of [`glb`].
    fn glb_parts(scale: f32, with_indices: bool) -> (String, Vec<u8>) {
        let pos: [[f32; 3]; 4] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]];
        let uv: [[f32; 2]; 4] = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
        let idx: [u16; 6] = [0, 1, 2, 0, 2, 3];
        let mut bin: Vec<u8> = pos.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
        bin.extend(uv.iter().flatten().flat_map(|x| x.to_le_bytes()));
        bin.extend(idx.iter().flat_map(|x| x.to_le_bytes()));
        bin.extend([0u8; 4]);
        let indices = if with_indices { r#","indices":2"# } else { "" };
        let json = format!(
            r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
            "nodes":[{{"mesh":0,"scale":[{scale},{scale},{scale}]}}],
            "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0,"TEXCOORD_0":1}}{indices}}}]}}],
            "buffers":[{{"byteLength":{}}}],
            "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":48}},{{"buffer":0,"byteOffset":48,"byteLength":32}},
                           {{"buffer":0,"byteOffset":80,"byteLength":12}}],
            "accessors":[{{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},
                         {{"bufferView":1,"componentType":5126,"count":4,"type":"VEC2"}},
                         {{"bufferView":2,"componentType":5123,"count":6,"type":"SCALAR"}}]}}"#,
            bin.len()
        );
        (json, bin)
    }

    /// A GLB of the JSON (padded with spaces) and binary chunks.
    fn chunked(json: &str, bin: &[u8]) -> Vec<u8> {
        let mut json = json.as_bytes().to_vec();
        while !json.len().is_multiple_of(4) {
            json.push(b' ');
        }
        let total = 12 + 8 + json.len() + 8 + bin.len();
        let mut out = Vec::new();
        out.extend(b"glTF");
        out.extend(2u32.to_le_bytes());
        out.extend((total as u32).to_le_bytes());
        out.extend((json.len() as u32).to_le_bytes());
        out.extend(b"JSON");
        out.extend(json);
        out.extend((bin.len() as u32).to_le_bytes());
        out.extend(b"BIN\0");
        out.extend(bin);
        out
    }

    /// `glb(1.0, true)` with the first `from` in its JSON replaced by `to`.
    fn glb_with(from: &str, to: &str) -> Vec<u8> {
        let (json, bin) = glb_parts(1.0, true);
        assert!(json.contains(from), "the fixture has `{from}`");
        chunked(&json.replacen(from, to, 1), &bin)
    }

    /// A primitive naming one accessor past the last, as its indices, an attribute or a morph
    /// target, is refused with an error naming the file and field. (An attribute used to panic inside
    /// the gltf crate's own validation, which follows the POSITION index unchecked: found by mutation
    /// testing in session 21.)
    #[test]
    fn an_accessor_one_past_the_last_is_refused() {
        for (from, to) in [
            (r#""indices":2"#, r#""indices":3"#),
            (r#""POSITION":0"#, r#""POSITION":3"#),
            (r#""TEXCOORD_0":1"#, r#""TEXCOORD_0":3"#),
        ] {
            let e = parse(Path::new("q.glb"), &glb_with(from, to)).unwrap_err().to_string();
            assert!(
                e.contains("q.glb: meshes:") && e.contains("names an accessor that does not exist"),
                "{e}"
            );
        }
        let b = glb_with(r#""TEXCOORD_0":1}"#, r#""TEXCOORD_0":1},"targets":[{"POSITION":7}]"#);
        let e = parse(Path::new("q.glb"), &b).unwrap_err().to_string();
        assert!(e.contains("q.glb: meshes:"), "{e}");
        // A node naming a mesh past the last.
        let e = parse(Path::new("q.glb"), &glb_with(r#""mesh":0"#, r#""mesh":1"#))
            .unwrap_err()
            .to_string();
        assert!(e.contains("q.glb: nodes:"), "{e}");
    }

    #[test]
    fn a_glb_quad_reads_with_its_node_scale_and_flipped_uvs() {
        let m = parse(Path::new("quad.glb"), &glb(0.01, true)).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(m.positions[2], Vec3::new(0.01, 0.01, 0.0));
        // glTF v = 1 at the bottom-left corner is OBJ v = 0.
        assert_eq!(m.uv.unwrap()[0], Vec2::new(0.0, 0.0));
    }

    #[test]
    fn bad_glb_files_name_the_field() {
        // Non-indexed: the first 3 vertices make one triangle, the 4th is left over: not whole triangles.
        let e = parse(Path::new("quad.glb"), &glb(1.0, false)).unwrap_err().to_string();
        assert!(
            e.contains("quad.glb: meshes:") && e.contains("whole number of triangles"),
            "{e}"
        );
        let e = parse(Path::new("x.glb"), b"glTF junk").unwrap_err().to_string();
        assert!(e.contains("x.glb: gltf: not a valid glTF/GLB"), "{e}");
    }
}
