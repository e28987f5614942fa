//! drape-formats: every file format drape reads or writes, one module each.
//!
//! Motion readers (AMASS, BVH, DeepMimic, glTF, CLOTH3D), animation cache writers (USD, glTF/GLB, PC2),
//! images (EXR, PNG) and preview rendering. A format knows nothing of networks (DESIGN.md §4).

pub mod atomic;
pub mod cache;
pub mod image;
pub mod limits;
pub mod mesh;
pub mod motion;
pub mod names;
pub mod npz;
pub mod preview;
