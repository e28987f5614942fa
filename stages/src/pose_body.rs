//! Pose the body: forward kinematics and skinning of the body mesh (world space, for collisions, the
//! body output and previews), and the garment vertices' blended transforms in canonical space (global
//! orientation removed), which the reconstruct stage skins the draped garment with.

use drape_body::unpose::GarmentFrame;
use drape_pipeline::{FrameMeta, StageError, Transform};

use crate::frame::DrapeFrame;

pub struct PoseBody;

impl Transform for PoseBody {
    type In = DrapeFrame;
    type Out = DrapeFrame;

    fn apply(&mut self, _: &FrameMeta, mut f: DrapeFrame) -> Result<DrapeFrame, StageError> {
        let model = &f.seq.assets.model;
        f.body = model.pose(&f.seq.betas, &f.pose).vertices; // [V] metres
        f.garment_frame = Some(GarmentFrame::new(model, &f.seq.binding, &f.seq.betas, &f.pose));
        Ok(f)
    }
}
