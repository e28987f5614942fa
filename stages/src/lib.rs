//! drape-stages: the domain stages of the drape graph (read motion, pose body, encode conditions,
//! pyramid levels, reconstruct and skin, post-process, cache sinks) and graph assembly from a job config.
//! All domain meaning lives here; drape-pipeline stays generic.
//!
//! One component per file (DESIGN.md §5): [`read_motion`] (the source), [`pose_body`], [`encode`],
//! [`level`], [`skin`], [`post`], the [`sinks`]; [`drape`] assembles them; [`sequence`] and [`garment`]
//! prepare what a sequence needs; [`pyramids`] holds the trained pyramids; [`batch`] runs job files;
//! [`farm`] splits them into render-farm tasks (OpenJD bundles, chunks, the stitch).

#![deny(unreachable_pub)]

// The binary depends on this crate alone (DESIGN.md §4); it reaches the lower crates through these.
pub use drape_body as body;
pub use drape_formats as formats;
pub use drape_model as model;
pub use drape_pipeline as pipeline;
pub use drape_sim as sim;

pub mod batch;
pub mod config;
pub mod custom;
pub mod demo;
pub mod drape;
pub mod encode;
pub mod error;
pub mod eval;
pub mod farm;
pub mod frame;
pub mod garment;
pub mod graph_file;
pub mod level;
pub mod memory;
pub mod output;
pub mod plugin;
pub mod pose_body;
pub mod post;
pub mod pyramids;
pub mod read_motion;
pub mod report;
pub mod sequence;
pub mod simulate;
pub mod sinks;
pub mod skin;
pub mod summary;
pub mod train_run;
pub mod training_set;
