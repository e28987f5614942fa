//! `PreviewSink`: a PNG contact sheet per sequence (`.png` outputs) of a few frames spread evenly over
//! it, the garment drawn over the body from the front and the side, so a drape can be looked at.
//! Keeps only the picked frames' meshes (bounded memory); written to a temporary name, then renamed.

use std::path::PathBuf;

use drape_body::preview::{BODY_COLOUR, PreviewMesh, contact_sheet_meshes};
use drape_pipeline::FrameMeta;
use glam::Vec3;

use crate::frame::DrapedFrame;
use crate::output::OutputKind;
use crate::sequence::Sequence;
use crate::sinks::per_sequence::{Finished, SequenceSink, SinkError};

const GARMENT_COLOUR: [f32; 3] = [0.85, 0.45, 0.3];

/// Is frame `i` (0-based in a range of `n`) one of `count` picks spread evenly over it, first and last
/// included?
pub(crate) fn picked(i: usize, n: usize, count: usize) -> bool {
    let k = count.max(1).min(n);
    (0..k).any(|j| j * (n - 1) / (k - 1).max(1) == i)
}

/// Write `sheet` to `out` under a temporary name first, so a failed write leaves nothing there.
pub(crate) fn write_sheet(
    sheet: &drape_formats::preview::ContactSheet,
    out: &std::path::Path,
) -> Result<(), SinkError> {
    // The sheet writes through a temporary and renames it into place itself.
    sheet.write_png(out).map_err(|sheet| SinkError::Preview { sheet })
}

/// A picked frame: (tile centre, garment, body), metres.
pub(crate) type Picked = (Vec3, Vec<Vec3>, Vec<Vec3>);

/// The contact sheet of `frames`: the garment (`garment_faces`) over the body (`body_faces`), views fixed
/// from the first frame's root rotation `facing`.
pub(crate) fn draw_sheet(
    frames: &[Picked],
    body_faces: &[[u32; 3]],
    garment_faces: &[[u32; 3]],
    facing: glam::Quat,
) -> drape_formats::preview::ContactSheet {
    let layers: Vec<(Vec3, Vec<PreviewMesh<'_>>)> = frames
        .iter()
        .map(|(root, g, b)| {
            let meshes = vec![
                PreviewMesh {
                    vertices: b,
                    faces: body_faces,
                    colour: BODY_COLOUR,
                },
                PreviewMesh {
                    vertices: g,
                    faces: garment_faces,
                    colour: GARMENT_COLOUR,
                },
            ];
            (*root, meshes)
        })
        .collect();
    contact_sheet_meshes(&layers, facing)
}

/// Draws each sequence's contact sheet (run through [`PerSequence`](crate::sinks::PerSequence)).
pub struct PreviewSink {
    /// Frames per sheet.
    pub count: usize,
}

impl PreviewSink {
    pub fn new(count: usize) -> PreviewSink {
        PreviewSink { count: count.max(1) }
    }

    fn outputs(seq: &Sequence) -> Vec<PathBuf> {
        seq.spec
            .outputs
            .iter()
            .filter(|o| o.kind() == OutputKind::Png)
            .map(|o| o.path().to_path_buf())
            .collect()
    }

    fn write_sheets(&self, seq: &Sequence, frames: &[Picked]) -> Result<Vec<PathBuf>, SinkError> {
        let facing = seq.retargeter.pose(&seq.motion, seq.frames.start).rotations[0];
        let sheet = draw_sheet(frames, &seq.assets.model.faces, &seq.garment.faces, facing);
        let mut written = Vec::new();
        for out in Self::outputs(seq) {
            write_sheet(&sheet, &out)?;
            written.push(out);
        }
        Ok(written)
    }
}

impl SequenceSink for PreviewSink {
    /// The picked frames so far: (root, garment, body).
    type Open = Vec<Picked>;

    fn open(&mut self, _seq: &Sequence) -> Result<Vec<Picked>, SinkError> {
        Ok(Vec::new())
    }

    fn write(&mut self, open: &mut Vec<Picked>, meta: &FrameMeta, f: &DrapedFrame) -> Result<(), SinkError> {
        let seq = &f.seq;
        if !Self::outputs(seq).is_empty() && picked(meta.frame as usize, seq.frames.len(), self.count) {
            let v = |p: &[[f32; 3]]| p.iter().map(|&x| Vec3::from(x)).collect::<Vec<_>>();
            let body = v(&f.body);
            // The root: the body's centroid is near enough to centre a tile.
            let root = body.iter().copied().sum::<Vec3>() / body.len().max(1) as f32;
            open.push((root, v(&f.garment), body));
        }
        Ok(())
    }

    fn finish(&mut self, frames: Vec<Picked>, seq: &Sequence) -> Result<Finished, SinkError> {
        if Self::outputs(seq).is_empty() {
            return Ok(Finished::default());
        }
        let files = self.write_sheets(seq, &frames)?;
        Ok(Finished::files(files))
    }
}
