//! A garment mesh from another tool, by extension: `.obj` (drape-body's reader), `.gltf`/`.glb`
//! (drape-formats'), repaired ([`super::repair`]) and with its file's numbers untouched otherwise.

use std::path::{Path, PathBuf};

use crate::garment::foreign::repair::{RepairError, RepairReport, repair};
use crate::garment::mesh::{CornerUv, ObjError, read_obj_mesh};

/// A mesh as stored (file units and axes), repaired.
#[derive(Clone, Debug)]
pub struct ForeignMesh {
    pub path: PathBuf,
    /// [V] file units.
    pub vertices: Vec<glam::Vec3>,
    /// [F] triangles.
    pub faces: Vec<[u32; 3]>,
    pub uv: Option<CornerUv>,
    pub repair: RepairReport,
}

#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error(transparent)]
    Obj(#[from] ObjError),
    #[error(transparent)]
    Gltf(#[from] drape_formats::mesh::MeshFileError),
    #[error("{}: not a mesh drape reads (expected .obj, .gltf or .glb)", path.display())]
    Extension { path: PathBuf },
    #[error("{}: {source}", path.display())]
    Repair {
        path: PathBuf,
        #[source]
        source: RepairError,
    },
}

/// Read and repair a garment mesh.
pub fn read(path: &Path) -> Result<ForeignMesh, ReadError> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let (vertices, faces, uv) = match ext.as_str() {
        "obj" => {
            let m = read_obj_mesh(path)?;
            (m.vertices, m.faces, m.uv)
        }
        "gltf" | "glb" => {
            let m = drape_formats::mesh::gltf::read(path)?;
            // glTF's UVs are per vertex: each corner takes its vertex's.
            let uv = m.uv.map(|values| CornerUv {
                values,
                indices: m.triangles.iter().flatten().copied().collect(),
            });
            (m.positions, m.triangles, uv)
        }
        _ => return Err(ReadError::Extension { path: path.into() }),
    };
    let r = repair(&vertices, &faces, uv.as_ref()).map_err(|source| ReadError::Repair {
        path: path.into(),
        source,
    })?;
    Ok(ForeignMesh {
        path: path.into(),
        vertices: r.vertices,
        faces: r.faces,
        uv: r.uv,
        repair: r.report,
    })
}
