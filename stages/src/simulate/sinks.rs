//! The simulation graph's sinks: the animation caches and the PNG contact sheet.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use drape_body::BodyModel;
use drape_body::garment::mesh::CornerUv;
use drape_formats::cache::{AnimatedMeshWriter, MeshDesc, MeshFrame, MeshTopology, UsdEncoding};
use drape_pipeline::{FrameMeta, Sink, StageError};
use drape_sim::SimFrame;

use super::LoadedGarment;
use crate::sinks::cache::{MeshPoints, point_velocities, uv_set};

/// Which meshes a cache sink writes.
#[derive(Clone, Copy, PartialEq)]
pub(super) enum Parts {
    Garment,
    Body,
    Both,
}

/// Writes simulated frames to an animation cache; discards it on abort. Where the cache stores
/// velocities (USD) a frame is held until the next arrives, for its central difference.
pub(super) struct CacheSink {
    pub(super) path: PathBuf,
    pub(super) writer: Option<Box<dyn AnimatedMeshWriter>>,
    pub(super) parts: Parts,
    pub(super) files: Arc<Mutex<Vec<PathBuf>>>,
    /// Frames per second, for velocities; `None`: the cache stores none.
    pub(super) velocity_fps: Option<f64>,
    /// The points of the frame before the held one, and of the held one.
    pub(super) before: Option<MeshPoints>,
    pub(super) held: Option<MeshPoints>,
}

impl CacheSink {
    /// Write the frame of `garment` and `body` points, with (where the cache stores them) its
    /// velocities from `self.before` and `next`.
    fn put(&mut self, garment: &[[f32; 3]], body: &[[f32; 3]], next: Option<&MeshPoints>) -> Result<(), StageError> {
        let w = self
            .writer
            .as_mut()
            .ok_or_else(|| StageError::new(format!("{}: already finished", self.path.display())))?;
        let before = self.before.as_ref();
        let vel = |cur: &[[f32; 3]], pick: fn(&MeshPoints) -> &[[f32; 3]]| {
            self.velocity_fps
                .map(|fps| point_velocities(before.map(pick), cur, next.map(pick), fps))
        };
        let (gv, bv) = (vel(garment, |p| &p.garment), vel(body, |p| &p.body));
        let g = MeshFrame {
            velocities: gv.as_deref(),
            ..MeshFrame::points(garment)
        };
        let b = MeshFrame {
            velocities: bv.as_deref(),
            ..MeshFrame::points(body)
        };
        let frames: Vec<MeshFrame<'_>> = match self.parts {
            Parts::Garment => vec![g],
            Parts::Body => vec![b],
            Parts::Both => vec![g, b],
        };
        w.write_frame(&frames).map_err(StageError::new)
    }
}

pub(super) fn as_arrays(p: &[glam::Vec3]) -> &[[f32; 3]] {
    // glam::Vec3 is #[repr(C)] of three f32: the same layout as [f32; 3].
    // SAFETY: same size, alignment 4 and field order; the slice length is unchanged.
    unsafe { std::slice::from_raw_parts(p.as_ptr().cast::<[f32; 3]>(), p.len()) }
}

impl Sink for CacheSink {
    type In = SimFrame;

    fn write(&mut self, _meta: &FrameMeta, f: &SimFrame) -> Result<(), StageError> {
        let (garment, body) = (as_arrays(&f.garment), as_arrays(&f.body));
        if self.velocity_fps.is_none() {
            return self.put(garment, body, None);
        }
        let cur = MeshPoints {
            garment: garment.to_vec(),
            body: body.to_vec(),
        };
        if let Some(h) = self.held.take() {
            self.put(&h.garment, &h.body, Some(&cur))?;
            self.before = Some(h);
        }
        self.held = Some(cur);
        Ok(())
    }

    fn finish(&mut self) -> Result<(), StageError> {
        if let Some(h) = self.held.take() {
            self.put(&h.garment, &h.body, None)?;
        }
        if let Some(w) = self.writer.take() {
            let files = w.finish().map_err(StageError::new)?;
            self.files
                .lock()
                .map_err(|_| StageError::new("files lock"))?
                .extend(files);
        }
        Ok(())
    }

    fn abort(&mut self) {
        if let Some(w) = self.writer.take() {
            w.abort();
        }
    }
}

pub(super) fn mesh_desc(name: &str, points: usize, faces: &[[u32; 3]], uv: Option<&CornerUv>) -> MeshDesc {
    MeshDesc {
        name: name.into(),
        topology: MeshTopology {
            uvs: uv.map(uv_set),
            ..MeshTopology::triangles(points, faces)
        },
        has_normals: false,
        has_velocities: false,
    }
}

/// USD caches store velocities; PC2 and GLB do not.
pub(super) fn stores_velocities(path: &Path) -> bool {
    UsdEncoding::from_path(path).is_some()
}

/// Keeps a few evenly spread frames and draws them as a contact sheet when the run finishes (nothing is
/// written for a run that fails or is cancelled).
pub(super) struct PreviewSheet {
    pub(super) path: PathBuf,
    pub(super) count: usize,
    /// Frames in the run.
    pub(super) total: usize,
    /// The first frame's root rotation: the views are fixed from it.
    pub(super) facing: glam::Quat,
    pub(super) model: Arc<BodyModel>,
    pub(super) garment: Arc<LoadedGarment>,
    /// The frames kept so far.
    pub(super) picked: Vec<crate::sinks::preview::Picked>,
    pub(super) files: Arc<Mutex<Vec<PathBuf>>>,
}

impl Sink for PreviewSheet {
    type In = SimFrame;

    fn write(&mut self, meta: &FrameMeta, f: &SimFrame) -> Result<(), StageError> {
        if crate::sinks::preview::picked(meta.frame as usize, self.total, self.count) {
            let centre = f.body.iter().copied().sum::<glam::Vec3>() / f.body.len().max(1) as f32;
            self.picked.push((centre, f.garment.clone(), f.body.clone()));
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), StageError> {
        let sheet = crate::sinks::preview::draw_sheet(
            &self.picked,
            &self.model.faces,
            &self.garment.garment.faces,
            self.facing,
        );
        crate::sinks::preview::write_sheet(&sheet, &self.path).map_err(StageError::new)?;
        self.files
            .lock()
            .map_err(|_| StageError::new("files lock"))?
            .push(self.path.clone());
        Ok(())
    }
}
