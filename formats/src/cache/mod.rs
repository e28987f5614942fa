//! Animation cache writers (and the PC2 readers): the generic animated-mesh API of [`mesh`], and one
//! module per format. Sinks in drape-stages drive them frame by frame; nothing here knows of bodies.
//!
//! Every writer writes under a temporary name and renames on success; an error or `abort` leaves no
//! file under the final name. Memory does not grow with the sequence (per format details in each module).

mod atomic;
pub mod error;
pub mod gltf;
pub mod mesh;
pub mod pc2;
pub mod usd;

use std::path::Path;

pub use error::{CacheError, CacheResult};
pub use gltf::{GltfCacheDesc, GltfCacheWriter, Skeleton, SkinnedMeshDesc, Trs};
pub use mesh::{AnimatedMeshWriter, CacheMeta, MeshDesc, MeshFrame, MeshTopology, UvSet};
pub use pc2::{Pc2Cache, Pc2Writer, read_pc2, read_pc16};
pub use usd::{UsdCacheOptions, UsdCacheWriter, UsdEncoding};

/// Opens the writer the extension asks for: `.usda`/`.usdc`/`.usd` (clip chunks of `clip_frames` if
/// given), `.pc2` (one mesh) or `.glb` (every mesh as morph targets; a skinned body needs
/// [`GltfCacheWriter::create`] with a [`SkinnedMeshDesc`]).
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
    match path.extension().and_then(|e| e.to_str()) {
        Some("pc2") => Ok(Box::new(Pc2Writer::create(path, meta)?)),
        _ => Err(CacheError::invalid(
            path,
            "extension",
            "expected .usda, .usdc, .usd or .pc2",
        )),
    }
}
