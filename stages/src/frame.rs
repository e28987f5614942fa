//! The payloads of the drape graph. A [`DrapeFrame`] moves through the compute stages, each filling its
//! part; the last compute stage turns it into a [`DrapedFrame`], which the sinks share (read-only).

use std::sync::Arc;

use drape_body::BodyPose;
use drape_body::unpose::GarmentFrame;
use drape_model::Conditions;
use drape_model::burn::prelude::Tensor;
use glam::Vec3;

use crate::sequence::Sequence;

/// A frame in flight through the compute stages.
pub struct DrapeFrame {
    pub seq: Arc<Sequence>,
    /// Frame index in the motion file (the pipeline's frame index counts from the range start).
    pub motion_frame: usize,
    pub pose: BodyPose,
    /// The garment vertices' blended transforms and offsets this frame (set by the pose stage).
    pub garment_frame: Option<GarmentFrame>,
    /// [V] the posed body in world space, metres (set by the pose stage).
    pub body: Vec<Vec3>,
    /// Model mode: the tensors handed from level to level.
    pub model: Option<ModelState>,
}

/// The sampling path's state between pyramid-level stages.
pub struct ModelState {
    pub conds: Conditions,
    /// The condition code `[1, Cc, 8, 4]`, computed once per frame for all levels.
    pub z_cond: Tensor<4>,
    /// The previous level's prediction upscaled to the next level `[1, 3, h, w]`.
    pub carry: Option<Tensor<4>>,
    /// The accumulated prediction of the last level run `[1, 3, h, w]`.
    pub prediction: Option<Tensor<4>>,
    /// Levels run so far.
    pub levels_run: usize,
}

/// A draped frame as the sinks see it.
#[derive(Clone)]
pub struct DrapedFrame {
    pub seq: Arc<Sequence>,
    pub motion_frame: usize,
    /// The body pose (the skinned body of a GLB is animated by its joints).
    pub pose: BodyPose,
    /// [N] garment vertices in world space, metres.
    pub garment: Vec<[f32; 3]>,
    /// [N] garment vertex normals (unit).
    pub normals: Vec<[f32; 3]>,
    /// [V] the posed body in world space, metres.
    pub body: Vec<[f32; 3]>,
    /// Garment vertices found inside the body before the push-out (all of them if it is off).
    pub inside: usize,
    /// Garment vertices the push-out moved.
    pub pushed: usize,
    /// Garment vertices still inside the body after the push-out (`None`: not counted; a second query,
    /// done only when a quality report asks for it).
    pub inside_after: Option<usize>,
}
