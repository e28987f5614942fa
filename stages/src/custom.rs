//! Stages of your own in the drape graph, for a Rust program that embeds drape: a [`FrameStage`]
//! sees every draped frame after the skin stage (world-space garment and body points) and hands it
//! on, changed or not. Insert it after a named stage of the run's config
//! ([`RunConfig::insert_after`](crate::config::RunConfig::insert_after)); `examples/custom_stage.rs`
//! runs one end to end.
//!
//! ```no_run
//! use drape_stages::custom::{CustomStage, FrameStage};
//! use drape_stages::error::BoxError;
//! use drape_stages::frame::DrapedFrame;
//!
//! /// Lifts the garment by 1 cm (the push-out, after it, still keeps it off the body).
//! struct Lift;
//! impl FrameStage for Lift {
//!     fn apply(&mut self, mut f: DrapedFrame) -> Result<DrapedFrame, BoxError> {
//!         f.garment.iter_mut().for_each(|p| p[1] += 0.01);
//!         Ok(f)
//!     }
//! }
//! # fn config() -> drape_stages::config::RunConfig { unimplemented!() }
//! let mut config = config(); // a RunConfig, as `drape run` builds one from its flags
//! config.insert_after("skin", CustomStage::new("lift", 1, |_worker| Lift)).unwrap();
//! ```

use std::sync::Arc;

use drape_body::garment::mesh::vertex_normals;
use drape_pipeline::{FrameMeta, StageError, Transform};
use serde::{Serialize, Serializer};

use crate::error::BoxError;
use crate::frame::DrapedFrame;

/// A stage of your own: one value per worker (per-worker state needs no locking). Frames reach a
/// stage's workers in any order; each carries its sequence and motion frame.
pub trait FrameStage: Send + 'static {
    /// The frame, changed or not. An error stops the run (the message is shown with the stage's name
    /// and the frame); outputs of unfinished sequences are not left. Any error type goes (`?`), or a
    /// message: `Err("why".into())`.
    fn apply(&mut self, frame: DrapedFrame) -> Result<DrapedFrame, BoxError>;
    /// The input ended (every frame was applied).
    fn finish(&mut self) -> Result<(), BoxError> {
        Ok(())
    }
}

type Factory = Arc<dyn Fn(usize) -> Box<dyn FrameStage> + Send + Sync>;

/// A named stage of your own and how to make one per worker.
#[derive(Clone)]
pub struct CustomStage {
    pub name: String,
    pub workers: usize,
    make: Factory,
}

impl CustomStage {
    /// `make(worker)` makes the stage of each of `workers` workers.
    pub fn new<S: FrameStage>(
        name: impl Into<String>,
        workers: usize,
        make: impl Fn(usize) -> S + Send + Sync + 'static,
    ) -> Self {
        CustomStage {
            name: name.into(),
            workers: workers.max(1),
            make: Arc::new(move |w| Box::new(make(w))),
        }
    }

    pub(crate) fn transform(&self, worker: usize) -> CustomTransform {
        CustomTransform {
            stage: (self.make)(worker),
        }
    }
}

impl std::fmt::Debug for CustomStage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CustomStage({}, {} workers)", self.name, self.workers)
    }
}

/// Stages are equal by name and workers (the code cannot be compared).
impl PartialEq for CustomStage {
    fn eq(&self, o: &Self) -> bool {
        self.name == o.name && self.workers == o.workers
    }
}

/// In a fingerprint a custom stage is its name: what its code does is the caller's to version.
impl Serialize for CustomStage {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.name)
    }
}

/// A [`FrameStage`] as a graph transform: its normals recomputed from the points it hands on.
pub(crate) struct CustomTransform {
    stage: Box<dyn FrameStage>,
}

impl Transform for CustomTransform {
    type In = DrapedFrame;
    type Out = DrapedFrame;

    fn apply(&mut self, _meta: &FrameMeta, f: DrapedFrame) -> Result<DrapedFrame, StageError> {
        let what = format!("frame {} of {}", f.motion_frame, f.seq.name());
        let n = f.garment.len();
        let mut f = self
            .stage
            .apply(f)
            .map_err(|e| StageError::new(format!("{what}: {e}")))?;
        if f.garment.len() != n {
            return Err(StageError::new(format!(
                "{what}: handed on {} garment points for {n}",
                f.garment.len()
            )));
        }
        let v: Vec<glam::Vec3> = f.garment.iter().map(|&p| p.into()).collect();
        f.normals = vertex_normals(&v, &f.seq.garment.faces)
            .iter()
            .map(|n| n.to_array())
            .collect();
        Ok(f)
    }

    fn finish(&mut self) -> Result<(), StageError> {
        self.stage.finish().map_err(StageError::new)
    }
}
