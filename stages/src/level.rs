//! One pyramid level as a stage of its own (DESIGN.md §1): level 0 of frame t+1 runs while level 3 of
//! frame t does. Decodes the sequence's fixed latent for this level with the frame's condition code,
//! adds the upscaled previous prediction and upscales for the next level. Frames whose model has fewer
//! levels, or that stop earlier (`--levels`), pass through.

use drape_model::{Pyramid, PyramidConfig};
use drape_pipeline::{FrameMeta, StageError, Transform};

use crate::frame::DrapeFrame;
use crate::pyramids::tensor;

pub struct PyramidLevelStage {
    pub level: usize,
    pub models: [Option<(Pyramid, PyramidConfig)>; 2],
    pub device: drape_model::burn::prelude::Device,
}

impl Transform for PyramidLevelStage {
    type In = DrapeFrame;
    type Out = DrapeFrame;

    fn apply(&mut self, _: &FrameMeta, mut f: DrapeFrame) -> Result<DrapeFrame, StageError> {
        let seq = f.seq.clone();
        let (Some(sm), Some(state)) = (&seq.model, f.model.as_mut()) else {
            return Ok(f);
        };
        let i = self.level;
        if i > sm.last_level {
            return Ok(f);
        }
        let Some((pyramid, _)) = &self.models[seq.topology_kind() as usize] else {
            return Err(StageError::new(format!("{}: no model for its topology", seq.name())));
        };
        let (lat, shape) = &sm.latents[i];
        let step = pyramid.sample_level(
            i,
            &state.conds,
            &state.z_cond,
            tensor(lat, *shape, &self.device), // [1, C, 8, 4]
            state.carry.take(),
            i == sm.last_level,
        );
        state.prediction = Some(step.prediction); // [1, 3, h, w]
        state.carry = step.upscaled; // [1, 3, 2h, 2w]
        state.levels_run = i + 1;
        Ok(f)
    }
}
