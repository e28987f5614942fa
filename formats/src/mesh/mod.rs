//! Static triangle meshes (a garment's shape as another tool exported it): glTF 2.0 / GLB.
//!
//! OBJ is read by drape-body (`garment::mesh`), where garments were first read; glTF lives here with
//! the other glTF code. The result is the file's own numbers in the file's own axes and units: drape
//! converts them where it knows what they mean (`drape garment fit`).

pub mod gltf;

use glam::{Vec2, Vec3};

/// A triangle mesh as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct StaticMesh {
    /// [V] positions in the file's units and axes.
    pub positions: Vec<Vec3>,
    /// [F] triangles over `positions`, counter-clockwise as stored.
    pub triangles: Vec<[u32; 3]>,
    /// [V] texture coordinates (origin bottom left, v up, as OBJ and USD), where every vertex has one.
    pub uv: Option<Vec<Vec2>>,
}

/// Why a mesh file could not be read; names the file and the field.
#[derive(Debug, thiserror::Error)]
pub enum MeshFileError {
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {field}: {message}", path.display())]
    Invalid {
        path: std::path::PathBuf,
        field: &'static str,
        message: String,
    },
}
