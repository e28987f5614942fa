//! The simulation graph: ground truth from the reference cloth simulator (drape-sim).
//!
//! ```text
//! pose (motion frames retargeted onto the body) ─▶ simulate (1 worker: the cloth state) ─┬▶ cache (USD | PC2 | GLB)
//!                                                                                       ├▶ body cache (PC2 + --with-body)
//!                                                                                       ├▶ preview (PNG sheet, --preview)
//!                                                                                       └▶ quality
//! ```
//!
//! The simulator is stateful (frame t needs frame t − 1), so it runs one worker; the pose source runs
//! ahead of it by the edge capacity. Cache sinks write under temporary names and rename on finish, so a
//! cancelled or failed run leaves no file under the final name. [`run_dataset`] runs many such graphs,
//! one per (motion, garment, fabric) item, on a pool of threads into a data set folder
//! (`drape_sim::dataset`).

use std::path::PathBuf;

use drape_body::garment::{self, file};
use drape_pipeline::PipelineError;
use drape_sim::dataset;

mod dataset_run;
mod garment_load;
mod graph;
mod sinks;

pub use crate::sinks::cache::body_cache_path;
pub use dataset_run::*;
pub use garment_load::*;
pub use graph::*;

#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    #[error(transparent)]
    Garment(#[from] crate::garment::GarmentError),
    #[error("unknown fabric `{0}`: expected cotton, denim, silk or leather")]
    Fabric(String),
    #[error("{}: {message}", path.display())]
    Output { path: PathBuf, message: String },
    #[error(transparent)]
    GarmentFile(#[from] file::GarmentFileError),
    #[error(transparent)]
    Joint(#[from] garment::parts::MissingJoint),
    #[error(transparent)]
    Motion(#[from] drape_formats::motion::MotionError),
    #[error(transparent)]
    Sequence(#[from] drape_sim::SequenceError),
    #[error(transparent)]
    Retarget(#[from] drape_body::retarget::RetargetError),
    #[error(transparent)]
    Cache(#[from] drape_formats::cache::CacheError),
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    #[error(transparent)]
    Dataset(#[from] dataset::DatasetError),
    #[error("{}: {message}", path.display())]
    Io { path: PathBuf, message: String },
}

pub use crate::garment::GarmentSpec;
