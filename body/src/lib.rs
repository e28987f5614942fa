//! drape-body: the body model (SMPL-style), skinning, garments on the body topology, registration,
//! the UV atlas, unposing into canonical space and geometry metrics.
//!
//! - [`BodyModel`]: template, faces, shape and pose blend shapes, joint regressor, skinning weights and
//!   kinematic tree; [`BodyModel::pose`] runs shape blending, forward kinematics and linear blend skinning.
//! - [`file`]: the versioned `.dbody` file the default body ships in; [`smpl_npz`]: a user's own SMPL
//!   model in the usual converted `.npz` form.
//! - [`makehuman`]: builds the default body from the CC0 MakeHuman assets (`drape body build`).
//! - [`retarget`]: maps any [`drape_formats::motion::Motion`] onto the body's rig; [`canonical`]: removes
//!   and restores the global orientation (the paper's canonical space).
//! - [`motion_cues`]: the root's effective gravity, spin and velocity per frame, the condition beyond
//!   the paper's single frame.

pub mod canonical;
pub mod default_body;
pub mod file;
pub mod garment;
pub mod linalg;
pub mod makehuman;
pub mod model;
pub mod motion_cues;
pub mod obj;
pub mod preview;
pub mod retarget;
pub mod skin;
pub mod smpl_npz;
pub mod unpose;
pub mod uv;

pub use model::{BodyModel, JointRegressor, SkinWeights};
pub use skin::{BodyPose, PosedBody};
