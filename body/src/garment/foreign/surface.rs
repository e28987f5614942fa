//! Signed distances to a body surface (posed or at rest), for placing a garment on it and measuring its
//! gap: the closest point through [`TriangleGrid`], signed by the interpolated vertex normal there.

use glam::Vec3;

use crate::garment::mesh::vertex_normals;
use crate::garment::register::TriangleGrid;

/// The closest point of the surface to a query.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceHit {
    pub face: u32,
    pub bary: [f32; 3],
    /// Metres.
    pub point: Vec3,
    /// Unit outward normal there.
    pub normal: Vec3,
    /// Signed distance of the query along `normal`, metres: negative inside.
    pub distance: f32,
}

/// A triangle mesh (the body) for closest-point queries within `radius`.
pub struct BodySurface<'a> {
    pub vertices: &'a [Vec3],
    pub faces: &'a [[u32; 3]],
    normals: Vec<Vec3>,
    grid: TriangleGrid<'a>,
    radius: f32,
}

impl<'a> BodySurface<'a> {
    /// `vertices` [V] metres, `faces` [F] CCW from outside; queries look `radius` metres far.
    pub fn new(vertices: &'a [Vec3], faces: &'a [[u32; 3]], radius: f32) -> BodySurface<'a> {
        BodySurface {
            vertices,
            faces,
            normals: vertex_normals(vertices, faces),
            grid: TriangleGrid::new(vertices, faces, radius),
            radius,
        }
    }

    pub fn radius(&self) -> f32 {
        self.radius
    }

    /// The closest surface point within the radius.
    pub fn closest(&self, p: Vec3) -> Option<SurfaceHit> {
        let (face, w, _) = self.grid.closest(p, self.radius)?;
        let t = self.faces[face as usize].map(|i| i as usize);
        let point = self.vertices[t[0]] * w[0] + self.vertices[t[1]] * w[1] + self.vertices[t[2]] * w[2];
        let normal =
            (self.normals[t[0]] * w[0] + self.normals[t[1]] * w[1] + self.normals[t[2]] * w[2]).normalize_or_zero();
        Some(SurfaceHit {
            face,
            bary: w,
            point,
            normal,
            distance: (p - point).dot(normal),
        })
    }

    /// Unsigned distance, clamped to the radius (a point with no surface near counts as that far).
    pub fn distance(&self, p: Vec3) -> f32 {
        self.grid.closest(p, self.radius).map_or(self.radius, |h| h.2)
    }
}

/// Mean of the smallest `keep` share of `d` (a trimmed mean: the far tail is the parts of the garment
/// the body does not explain yet, sleeves in another pose, a hem below the knees).
pub fn trimmed_mean(d: &mut [f32], keep: f32) -> f32 {
    if d.is_empty() {
        return 0.0;
    }
    let k = ((d.len() as f32 * keep).ceil() as usize).clamp(1, d.len());
    d.select_nth_unstable_by(k - 1, f32::total_cmp);
    d[..k].iter().sum::<f32>() / k as f32
}
