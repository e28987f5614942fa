//! Contact sheets of a posed body sequence: one column per frame, a front row and a side row.

use drape_formats::preview::{Camera, ContactSheet, Image, render_mesh};
use glam::{Quat, Vec2, Vec3};

use crate::skin::PosedBody;

/// Tile size in pixels and the world height a tile shows.
pub const TILE: usize = 256;
const VIEW_HEIGHT_M: f32 = 2.3;

/// One mesh of a preview frame: world vertices (metres), triangles and its base colour (RGB 0..1).
pub struct PreviewMesh<'a> {
    pub vertices: &'a [Vec3],
    pub faces: &'a [[u32; 3]],
    pub colour: [f32; 3],
}

/// The colour bodies are drawn in.
pub const BODY_COLOUR: [f32; 3] = [0.55, 0.65, 0.85];

/// Render `frames` (posed bodies) into a sheet. The views are fixed from the first frame's facing
/// (`facing0`: root rotation of the first frame), so turning and travelling show; each tile is centred
/// on that frame's root horizontally, on the standing height vertically.
pub fn contact_sheet(frames: &[PosedBody], faces: &[[u32; 3]], facing0: Quat) -> ContactSheet {
    let layers: Vec<(Vec3, Vec<PreviewMesh<'_>>)> = frames
        .iter()
        .map(|b| {
            let mesh = PreviewMesh {
                vertices: &b.vertices,
                faces,
                colour: BODY_COLOUR,
            };
            (b.joints.first().copied().unwrap_or(Vec3::ZERO), vec![mesh])
        })
        .collect();
    contact_sheet_meshes(&layers, facing0)
}

/// Render frames of several meshes each (a body and its garment, say) into a sheet: one column per
/// frame `(root, meshes)`, a front row and a side row, views fixed from `facing0` as [`contact_sheet`].
pub fn contact_sheet_meshes(frames: &[(Vec3, Vec<PreviewMesh<'_>>)], facing0: Quat) -> ContactSheet {
    let mut fwd = facing0 * Vec3::Z;
    fwd.y = 0.0;
    let fwd = fwd.try_normalize().unwrap_or(Vec3::Z);
    let left = Vec3::Y.cross(fwd);
    let ppm = TILE as f32 / VIEW_HEIGHT_M;
    let mut sheet = ContactSheet::new(TILE, TILE, frames.len().max(1));
    let mut rows: [Vec<Image>; 2] = [vec![], vec![]];
    for (root, meshes) in frames {
        for (row, look) in [-fwd, -left].into_iter().enumerate() {
            let centre = Vec3::new(root.x, VIEW_HEIGHT_M * 0.45, root.z);
            let cam = Camera {
                centre,
                forward: look,
                up: Vec3::Y,
                pixels_per_metre: ppm,
            };
            let mut img = Image::new(TILE, TILE, [235, 235, 230]);
            // The floor (y = 0) as a line, to see feet leave it.
            let y0 = cam.project(Vec3::new(root.x, 0.0, root.z), TILE, TILE).y;
            img.line(Vec2::new(0.0, y0), Vec2::new(TILE as f32, y0), [120, 120, 120]);
            for m in meshes {
                render_mesh(&mut img, &cam, m.vertices, m.faces, m.colour);
            }
            rows[row].push(img);
        }
    }
    for img in rows.into_iter().flatten() {
        // Sizes match by construction.
        let _ = sheet.push(img);
    }
    sheet
}
