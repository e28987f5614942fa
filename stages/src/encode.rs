//! Encode the conditions (model mode): the posed body's UV image in canonical space each frame, the
//! sequence's template image and mask (made once per sequence), and from them the condition code and
//! VAE_norm's normal map, once per frame for every level; for a model that reads them, the frame's
//! motion cues (`drape_body::motion_cues`).

use drape_body::motion_cues::{CUES, motion_cues};
use drape_body::unpose::GarmentFrame;
use drape_model::burn::prelude::{Tensor, TensorData};
use drape_model::{Conditions, Pyramid, PyramidConfig};
use drape_pipeline::{FrameMeta, StageError, Transform};

use crate::frame::{DrapeFrame, ModelState};
use crate::pyramids::tensor;

/// Holds this worker's copy of the models (burn modules are cheap to clone: parameters are shared).
pub struct EncodeConditions {
    pub models: [Option<(Pyramid, PyramidConfig)>; 2],
    pub device: drape_model::burn::prelude::Device,
}

impl Transform for EncodeConditions {
    type In = DrapeFrame;
    type Out = DrapeFrame;

    fn apply(&mut self, _: &FrameMeta, mut f: DrapeFrame) -> Result<DrapeFrame, StageError> {
        let seq = f.seq.clone();
        let Some(sm) = &seq.model else { return Ok(f) };
        let (pyramid, config) = self.models[seq.topology_kind() as usize]
            .as_ref()
            .ok_or_else(|| StageError::new(format!("{}: no model for its topology", seq.name())))?;
        let model = &seq.assets.model;
        let bframe = GarmentFrame::new(model, &sm.body_binding, &seq.betas, &f.pose);
        let body_canonical = bframe.skin_canonical(&sm.body_garment.rest); // [Vb] metres, canonical
        let [h, w] = sm.atlas;
        let d = &self.device;
        let body = tensor(&sm.body_image(&body_canonical), [1, 3, h, w], d); // [1, 3, H, W]
        let template = tensor(&sm.template, [1, 3, h, w], d); // [1, 3, H, W]
        let mask = tensor(&sm.mask, [1, 1, h, w], d); // [1, 1, H, W]
        let mut conds = Conditions::new(config, template, body, mask);
        if config.motion.is_some() {
            // The cues of this frame from the frames at and before it (the whole motion is at hand).
            let cues = motion_cues(|k| seq.retargeter.pose(&seq.motion, k), f.motion_frame, seq.fps);
            conds = conds.with_motion(Tensor::from_data(TensorData::new(cues.to_vec(), [1, CUES]), d));
        }
        let (lat, shape) = &sm.vae_norm_latent;
        let (z_cond, _normals) = pyramid
            .condition_code(&conds, &tensor(lat, *shape, d)) // [1, Cc, 8, 4]
            .map_err(|e| StageError::new(format!("{}: frame {}: {e}", seq.name(), f.motion_frame)))?;
        f.model = Some(ModelState {
            conds,
            z_cond,
            carry: None,
            prediction: None,
            levels_run: 0,
        });
        Ok(f)
    }
}
