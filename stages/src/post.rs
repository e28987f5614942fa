//! Post-processing of a draped frame: count garment vertices inside the body, optionally push them out
//! along the body normal to ε (the paper's collision margin), and compute the garment's vertex normals
//! for the caches.

use drape_body::garment::mesh::vertex_normals;
use drape_body::garment::register::TriangleGrid;
use drape_pipeline::{FrameMeta, StageError, Transform};
use glam::Vec3;

use crate::frame::DrapedFrame;

/// How deep below the body surface a vertex is still found (a garment vertex deeper than this inside a
/// limb is not seen, which only happens to a broken drape): 5 cm, also the grid cell.
const SEARCH_RADIUS_M: f32 = 0.05;

pub struct PostProcess {
    /// Push inside vertices out to this distance from the surface, metres; `None` leaves them.
    pub push_out: Option<f32>,
    /// Count the vertices still inside after the push-out (a pushed vertex can land inside another
    /// limb): a second closest-point query per frame, so only when a quality report wants it.
    pub recount: bool,
}

/// Garment vertices inside a closed body mesh, found by the closest body point and the sign against the
/// interpolated body normal there: `(index, closest point, outward unit normal)`.
pub fn inside_vertices(garment: &[Vec3], body: &[Vec3], faces: &[[u32; 3]]) -> Vec<(usize, Vec3, Vec3)> {
    closest_body_points(garment, body, faces)
        .into_iter()
        .enumerate()
        .filter_map(|(i, c)| {
            let (q, n) = c?;
            ((garment[i] - q).dot(n) < 0.0).then_some((i, q, n))
        })
        .collect()
}

/// Per garment vertex, the closest point of the body mesh within [`SEARCH_RADIUS_M`] and the
/// interpolated outward unit normal there (`None`: no body surface that near).
pub fn closest_body_points(garment: &[Vec3], body: &[Vec3], faces: &[[u32; 3]]) -> Vec<Option<(Vec3, Vec3)>> {
    let normals = vertex_normals(body, faces); // [V] unit
    // Only the body faces near the garment can be its closest (a t-shirt needs the torso and arms).
    let (lo, hi) = garment
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        });
    let (lo, hi) = (lo - Vec3::splat(SEARCH_RADIUS_M), hi + Vec3::splat(SEARCH_RADIUS_M));
    let near: Vec<[u32; 3]> = faces
        .iter()
        .filter(|t| {
            t.iter().any(|&i| {
                let p = body[i as usize];
                p.cmpge(lo).all() && p.cmple(hi).all()
            })
        })
        .copied()
        .collect();
    let faces = &near;
    let grid = TriangleGrid::new(body, faces, SEARCH_RADIUS_M);
    garment
        .iter()
        .map(|&p| {
            let (f, w, _) = grid.closest(p, SEARCH_RADIUS_M)?;
            let [a, b, c] = faces[f as usize].map(|k| k as usize);
            let q = body[a] * w[0] + body[b] * w[1] + body[c] * w[2];
            let n = (normals[a] * w[0] + normals[b] * w[1] + normals[c] * w[2]).normalize_or_zero();
            Some((q, n))
        })
        .collect()
}

impl Transform for PostProcess {
    type In = DrapedFrame;
    type Out = DrapedFrame;

    fn apply(&mut self, _: &FrameMeta, mut f: DrapedFrame) -> Result<DrapedFrame, StageError> {
        let g: Vec<Vec3> = f.garment.iter().map(|&p| Vec3::from(p)).collect();
        let body: Vec<Vec3> = f.body.iter().map(|&p| Vec3::from(p)).collect();
        let inside = inside_vertices(&g, &body, &f.seq.assets.model.faces);
        f.inside = inside.len();
        let mut g = g;
        if let Some(eps) = self.push_out {
            for &(i, q, n) in &inside {
                g[i] = q + n * eps;
            }
            f.pushed = inside.len();
            f.garment = g.iter().map(|p| p.to_array()).collect();
        }
        if self.recount {
            f.inside_after = Some(match self.push_out {
                Some(_) => inside_vertices(&g, &body, &f.seq.assets.model.faces).len(),
                None => f.inside,
            });
        }
        f.normals = vertex_normals(&g, &f.seq.garment.faces)
            .iter()
            .map(|n| n.to_array())
            .collect();
        Ok(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An octahedron of radius 1 about the origin (closed, CCW from outside).
    fn octahedron() -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let v = vec![Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
        let f = vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        (v.into_iter().map(|p| p * 0.1).collect(), f)
    }

    #[test]
    fn inside_points_are_found_and_pushed_out_to_epsilon() {
        let (body, faces) = octahedron();
        // The face (0, 2, 4) has its plane x + y + z = 0.1; its centroid direction is (1, 1, 1)/√3.
        let d = Vec3::ONE.normalize();
        let plane = 0.1 / 3f32.sqrt(); // distance of the face plane from the origin
        let pts = vec![d * (plane - 0.01), d * (plane + 0.01), Vec3::new(0.5, 0.5, 0.5)];
        let inside = inside_vertices(&pts, &body, &faces);
        assert_eq!(inside.iter().map(|x| x.0).collect::<Vec<_>>(), vec![0]);
        let (_, q, n) = inside[0];
        // The closest point is the face centre and the interpolated normal there is the face normal.
        assert!((q - d * plane).length() < 1e-5, "{q}");
        assert!((n - d).length() < 1e-4, "{n}");
        let pushed = q + n * 0.004;
        assert!(((pushed.dot(d)) - (plane + 0.004)).abs() < 1e-5);
    }
}
