//! drape-sim: the reference cloth simulator that makes the ground truth drape sequences for training.
//!
//! Method: XPBD (extended position-based dynamics, Macklin et al. 2016) in the "small steps" form
//! (Macklin et al. 2019): many substeps per frame with one constraint pass each. Chosen over projective
//! dynamics and VBD because
//! - it is unconditionally stable at the stiffness cloth needs (near-inextensible fabric) without a
//!   global solve, so a 5,000-vertex garment steps at interactive rates on two cores;
//! - compliance (the inverse stiffness) is time-step independent, so the fabric presets mean the same
//!   thing at every substep count, and the substep count can adapt to the body's speed;
//! - collisions are position projections inside the same loop: with substeps sized so the body moves
//!   less than a few millimetres each, a vertex never skips through a limb (no tunnelling on kicks).
//!
//! The crate is generic over the collider: a moving triangle mesh (the body, or a test sphere).

pub mod cloth;
pub mod collider;
pub mod dataset;
pub mod fabric;
pub mod fit;
pub mod geometry;
pub mod metrics;
pub mod partition;
pub mod repair;
pub mod sequence;
pub mod solver;
pub mod tether;

pub use cloth::{ClothError, ClothMesh};
pub use collider::{Collider, ColliderFrame, FrameSizeError};
pub use fabric::Fabric;
pub use metrics::{ClothQuality, edge_strain};
pub use sequence::{GarmentSim, MotionFrames, SequenceConfig, SequenceError, SequenceQuality, SimFrame, Waistband};
pub use solver::{SimConfig, SimError, Simulator, StepStats};
