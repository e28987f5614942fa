//! Animation cache writers (and the PC2 readers): the generic animated-mesh API of [`mesh`], and one
//! module per format. Sinks in drape-stages drive them frame by frame; nothing here knows of bodies.
//!
//! Every writer writes under a temporary name and renames on success; an error or `abort` leaves no
//! file under the final name. Memory does not grow with the sequence (per format details in each module).
//!
//! ```
//! use drape_formats::cache::{create_writer, CacheMeta, MeshDesc, MeshFrame, MeshTopology};
//!
//! let dir = tempfile::tempdir().unwrap();
//! let meta = CacheMeta {
//!     root_name: "Drape".into(),
//!     provenance: vec![],
//!     fps: 30.0,
//!     start_frame: 0,
//!     meshes: vec![MeshDesc {
//!         name: "garment".into(),
//!         topology: MeshTopology::triangles(3, &[[0, 1, 2]]),
//!         has_normals: false,
//!         has_velocities: false,
//!     }],
//! };
//! // 250-frame value clips; `None` writes one layer.
//! let mut cache = create_writer(&dir.path().join("shot.usdc"), &meta, Some(250)).unwrap();
//! for f in 0..10 {
//!     let y = f as f32 * 0.01; // metres, Y up
//!     cache.write_frame(&[MeshFrame::points(&[[0.0, y, 0.0], [1.0, y, 0.0], [0.0, y, 1.0]])]).unwrap();
//! }
//! let files = cache.finish().unwrap(); // shot.usdc, shot.clips/manifest.usdc, shot.clips/chunk_00000.usdc
//! assert_eq!(files.len(), 3);
//! ```

pub use crate::atomic::{remove_stale_temporaries, remove_stale_temporaries_in};
pub mod error;
pub mod gltf;
pub mod mesh;
pub mod obj;
pub mod pc2;
pub mod usd;

use std::path::Path;

pub use error::{CacheError, CacheResult};
pub use gltf::{GltfCacheDesc, GltfCacheWriter, Skeleton, SkinnedMeshDesc, Trs};
pub use mesh::{AnimatedMeshWriter, CacheMeta, MeshDesc, MeshFrame, MeshTopology, UvSet};
pub use obj::{ObjSequenceWriter, foreign_entry, obj_folder};
pub use pc2::{Pc2Cache, Pc2Writer, read_pc2, read_pc16};
pub use usd::{ClipChunk, UsdCacheOptions, UsdCacheWriter, UsdEncoding, write_clip_set};

/// A path's extension in lower case: `SHOT.USDC` is a `.usdc` everywhere, never accepted in one place
/// and refused in another.
pub fn lower_extension(path: &Path) -> Option<String> {
    Some(path.extension()?.to_str()?.to_ascii_lowercase())
}

/// Opens the writer the extension asks for: `.usda`/`.usdc`/`.usd` (clip chunks of `clip_frames` if
/// given), `.pc2` (one mesh), `.glb` (every mesh as morph targets; a skinned body needs
/// [`GltfCacheWriter::create`] with a [`SkinnedMeshDesc`]) or `.obj` (a folder of per-frame OBJs).
pub fn create_writer(
    path: &Path,
    meta: &CacheMeta,
    clip_frames: Option<usize>,
) -> CacheResult<Box<dyn AnimatedMeshWriter>> {
    if let Some(encoding) = UsdEncoding::from_path(path) {
        return Ok(Box::new(UsdCacheWriter::create(
            path,
            meta,
            UsdCacheOptions { encoding, clip_frames },
        )?));
    }
    match lower_extension(path).as_deref() {
        Some("pc2") => Ok(Box::new(Pc2Writer::create(path, meta)?)),
        Some("obj") => Ok(Box::new(ObjSequenceWriter::create(path, meta)?)),
        Some("glb") => Ok(Box::new(GltfCacheWriter::create(
            path,
            &GltfCacheDesc {
                meta: meta.clone(),
                skinned: None,
            },
        )?)),
        _ => Err(CacheError::invalid(
            path,
            "extension",
            "expected .usda, .usdc, .usd, .pc2, .glb or .obj",
        )),
    }
}
