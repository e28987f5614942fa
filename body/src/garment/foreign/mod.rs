//! Garments made elsewhere (issue 21): meshes exported from Marvelous Designer or CLO (millimetres or
//! centimetres), from a CLOTH3D or SMPL pipeline (T-pose), from a game asset (facing another axis), or
//! sized for another avatar. What is decided here is geometry only, cheap and before any simulation:
//!
//! - [`read`]: an OBJ, glTF or GLB as stored, checked and repaired ([`repair`]);
//! - [`units`]: metres, centimetres or millimetres and the up axis, from the mesh's size (milliseconds);
//! - [`place`]: facing, height and (when allowed) scale on the body, from how the garment's surface
//!   sits against it ([`surface`] answers the distances);
//! - [`pose`]: the arms' pose the garment was made in, from the direction of its sleeves.
//!
//! The fit itself (the body posed to match, the cloth settled on it by the simulator, inverse skinning
//! back to the rest pose, registration) is drape-sim's `fit`, which builds on these.

pub mod place;
pub mod pose;
pub mod read;
pub mod repair;
pub mod surface;
pub mod units;

pub use place::{PlaceError, PlaceOptions, Placement};
pub use pose::{ArmPose, PoseChoice};
pub use read::{ForeignMesh, ReadError};
pub use repair::{RepairError, RepairReport};
pub use units::{Units, UnitsError, UpAxis};
