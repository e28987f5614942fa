//! drape-stages: the domain stages of the drape graph (read motion, pose body, encode conditions,
//! pyramid levels, reconstruct and skin, post-process, cache sinks) and graph assembly from a job config.
//! All domain meaning lives here; drape-pipeline stays generic.

// The binary depends on this crate alone (DESIGN.md §4); it reaches the lower crates through these.
pub use drape_body as body;
pub use drape_formats as formats;
pub use drape_model as model;
pub use drape_pipeline as pipeline;
pub use drape_sim as sim;

pub mod demo;
pub mod simulate;
