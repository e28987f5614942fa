//! Reconstruct, reshape, skin, restore orientation and translation: the canonical garment (the network's
//! UV image read back at each vertex's UV, or in baseline mode the template itself) is skinned with the
//! frame's blended transforms into world space. A model whose UV image holds offsets from the template
//! (`UvTarget::TemplateOffset`) has them added to the template vertex by vertex.

use drape_body::uv::reconstruct;
use drape_model::config::UvTarget;
use drape_model::{Pyramid, PyramidConfig};
use drape_pipeline::{FrameMeta, StageError, Transform};
use glam::Vec3;

use crate::frame::{DrapeFrame, DrapedFrame};
use crate::pyramids::channel_last;

pub struct ReconstructSkin {
    /// This worker's models (model mode), by topology; empty slots in baseline mode.
    pub models: [Option<(Pyramid, PyramidConfig)>; 2],
}

impl ReconstructSkin {
    /// [N] the canonical garment from the network's output, metres.
    fn canonical(&self, f: &mut DrapeFrame) -> Result<Option<Vec<Vec3>>, StageError> {
        let seq = f.seq.clone();
        let (Some(sm), Some(state)) = (&seq.model, f.model.take()) else {
            return Ok(None);
        };
        let Some((pyramid, config)) = &self.models[seq.topology_kind() as usize] else {
            return Err(StageError::new(format!("{}: no model for its topology", seq.name())));
        };
        let prediction = state
            .prediction
            .ok_or_else(|| StageError::new(format!("{}: no pyramid level ran", seq.name())))?;
        let last = state.levels_run - 1;
        let uv = pyramid.prediction_at_atlas(last, prediction, &state.conds); // [1, 3, H, W]
        let [h, w] = sm.atlas;
        let values = uv
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| StageError::new(format!("{}: reading the UV image: {e:?}", seq.name())))?;
        let img = channel_last(&values, &sm.mask, h, w, 3); // [H, W, 3]
        let flat = reconstruct::bilinear(&sm.garment_plan, &img); // [N * 3], NaN where no UV reads
        let rest = &seq.garment.rest;
        let offset = config.target == UvTarget::TemplateOffset;
        let g = (0..rest.len())
            .map(|i| {
                let p = Vec3::new(flat[i * 3], flat[i * 3 + 1], flat[i * 3 + 2]);
                // A vertex whose UV pixels all fall outside the mask keeps its template position.
                match (p.is_finite(), offset) {
                    (true, true) => rest[i] + p,
                    (true, false) => p,
                    (false, _) => rest[i],
                }
            })
            .collect();
        Ok(Some(g))
    }
}

impl Transform for ReconstructSkin {
    type In = DrapeFrame;
    type Out = DrapedFrame;

    fn apply(&mut self, meta: &FrameMeta, mut f: DrapeFrame) -> Result<DrapedFrame, StageError> {
        let canonical = self.canonical(&mut f)?;
        let seq = f.seq.clone();
        let gf = f
            .garment_frame
            .as_ref()
            .ok_or_else(|| StageError::new(format!("{}: frame {}: body not posed", seq.name(), meta.frame)))?;
        let world = gf.skin(canonical.as_deref().unwrap_or(&seq.garment.rest)); // [N] metres, world
        if let Some(i) = world.iter().position(|p| !p.is_finite()) {
            return Err(StageError::new(format!(
                "{}: frame {}: garment vertex {i} is not finite after skinning",
                seq.name(),
                f.motion_frame
            )));
        }
        Ok(DrapedFrame {
            seq,
            motion_frame: f.motion_frame,
            pose: f.pose,
            garment: world.iter().map(|p| p.to_array()).collect(),
            normals: Vec::new(),
            body: f.body.iter().map(|p| p.to_array()).collect(),
            inside: 0,
            pushed: 0,
            inside_after: None,
        })
    }
}
