//! Quality figures of a simulated frame: strain against the template, penetration of the body.

use drape_body::garment::register::TriangleGrid;
use glam::Vec3;

use crate::cloth::Link;
use crate::collider::{Collider, ColliderFrame};

/// Edge strain |l − l₀| / l₀ over `links`: (mean, max).
pub fn edge_strain(points: &[Vec3], links: &[Link]) -> (f32, f32) {
    let (mut sum, mut max) = (0.0f64, 0.0f32);
    for l in links {
        let s = (points[l.a as usize].distance(points[l.b as usize]) - l.rest).abs() / l.rest.max(1e-9);
        sum += s as f64;
        max = max.max(s);
    }
    ((sum / links.len().max(1) as f64) as f32, max)
}

/// One frame's quality.
#[derive(Clone, Copy, Debug, Default)]
pub struct ClothQuality {
    /// Share of cloth vertices inside the body (signed distance < 0), percent.
    pub inside_percent: f32,
    pub mean_strain: f32,
    pub max_strain: f32,
    /// Mean edge strain of the template glued to the skinned body in this pose (set by
    /// [`crate::GarmentSim`]; 0 where there is no body model).
    pub glued_strain: f32,
}

/// Quality of `points` against `links` and the collider at `frame`. Penetrations deeper than
/// `depth` metres are not seen (the query looks that far); use a few centimetres.
pub fn quality(
    points: &[Vec3],
    links: &[Link],
    collider: &Collider,
    frame: &ColliderFrame,
    depth: f32,
) -> ClothQuality {
    quality_on(points, links, collider, frame, depth, None)
}

/// [`quality`] with the closest-point queries on `pool`'s threads (same result).
pub fn quality_on(
    points: &[Vec3],
    links: &[Link],
    collider: &Collider,
    frame: &ColliderFrame,
    depth: f32,
    pool: Option<&rayon::ThreadPool>,
) -> ClothQuality {
    let near = near_triangles(points, collider, frame, depth);
    let surface = Surface::new(frame, &near, depth);
    let is_inside = |p: &Vec3| surface.signed(*p).is_some_and(|c| c.distance < 0.0);
    let inside = match pool {
        Some(pool) => {
            use rayon::prelude::*;
            pool.install(|| points.par_iter().with_min_len(256).filter(|p| is_inside(p)).count())
        }
        None => points.iter().filter(|p| is_inside(p)).count(),
    };
    let (mean_strain, max_strain) = edge_strain(points, links);
    ClothQuality {
        inside_percent: 100.0 * inside as f32 / points.len().max(1) as f32,
        mean_strain,
        max_strain,
        glued_strain: 0.0,
    }
}

/// The collider's triangles whose boxes come within `depth` metres of the box of `points`: all that a
/// [`Surface`] query of those points can need.
pub fn near_triangles(points: &[Vec3], collider: &Collider, frame: &ColliderFrame, depth: f32) -> Vec<[u32; 3]> {
    let (lo, hi) = points
        .iter()
        .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(l, h), p| {
            (l.min(*p), h.max(*p))
        });
    let (lo, hi) = (lo - Vec3::splat(depth), hi + Vec3::splat(depth));
    collider
        .triangles
        .iter()
        .filter(|t| {
            let [a, b, c] = t.map(|i| frame.points[i as usize]);
            a.min(b).min(c).cmple(hi).all() && a.max(b).max(c).cmpge(lo).all()
        })
        .copied()
        .collect()
}

/// Where a point is against the collider at one pose, looking `depth` metres deep: far deeper than the
/// solver's per-substep query radius, so it also finds cloth that slipped in past it.
///
/// A plain grid (each triangle in the cells it overlaps, queries look at the 27 around) costs a fraction
/// of a swept, inflated hash at this radius, and answers the same closest point.
pub struct Surface<'a> {
    frame: &'a ColliderFrame,
    near: &'a [[u32; 3]],
    grid: TriangleGrid<'a>,
    depth: f32,
}

/// A point's closest surface point.
#[derive(Clone, Copy, Debug)]
pub struct SurfacePoint {
    /// Metres.
    pub point: Vec3,
    /// Unit outward normal there (interpolated vertex normals).
    pub normal: Vec3,
    /// Signed distance along `normal`, metres: negative inside.
    pub distance: f32,
}

impl<'a> Surface<'a> {
    /// The surface of `near` (see [`near_triangles`]) at `frame`.
    pub fn new(frame: &'a ColliderFrame, near: &'a [[u32; 3]], depth: f32) -> Self {
        Self {
            frame,
            near,
            grid: TriangleGrid::new(&frame.points, near, depth),
            depth,
        }
    }

    /// The closest surface point within `depth` of `p`.
    pub fn signed(&self, p: Vec3) -> Option<SurfacePoint> {
        let (f, w, _) = self.grid.closest(p, self.depth)?;
        let t = self.near[f as usize].map(|i| i as usize);
        let (x, nv) = (&self.frame.points, &self.frame.normals);
        let point = x[t[0]] * w[0] + x[t[1]] * w[1] + x[t[2]] * w[2];
        let normal = (nv[t[0]] * w[0] + nv[t[1]] * w[1] + nv[t[2]] * w[2]).normalize_or_zero();
        Some(SurfacePoint {
            point,
            normal,
            distance: (p - point).dot(normal),
        })
    }
}

/// Kinetic + gravitational potential energy, J, for masses in kg (infinite = pinned, skipped).
pub fn mechanical_energy(points: &[Vec3], velocities: &[Vec3], masses: &[f32], gravity: Vec3) -> f64 {
    let mut e = 0.0f64;
    for ((x, v), &m) in points.iter().zip(velocities).zip(masses) {
        if m.is_finite() {
            e += 0.5 * m as f64 * v.length_squared() as f64 - m as f64 * gravity.dot(*x) as f64;
        }
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collider::icosphere;

    #[test]
    fn inside_share_matches_the_swept_collider_query() {
        // Points scattered through a shell around a sphere: the grid answer must equal the collider's
        // own closest-point query (the one the solver uses) for every point.
        let (v, t) = icosphere(Vec3::new(0.1, 1.0, -0.2), 0.15, 3);
        let collider = Collider::new(t, v.len());
        let frame = collider.frame(v).unwrap();
        let mut seed = 7u32;
        let mut rnd = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32
        };
        let points: Vec<Vec3> = (0..3000)
            .map(|_| {
                let d = Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5).normalize_or(Vec3::X);
                Vec3::new(0.1, 1.0, -0.2) + d * (0.15 + (rnd() - 0.5) * 0.08)
            })
            .collect();
        let depth = 0.03;
        let sweep = collider.sweep(&frame, &frame, depth);
        let want = points
            .iter()
            .filter(|&&p| sweep.closest(p, 0.0).is_some_and(|c| c.distance < 0.0))
            .count();
        let q = quality(&points, &[], &collider, &frame, depth);
        let got = (q.inside_percent / 100.0 * points.len() as f32).round() as usize;
        assert_eq!(got, want);
        // Both see roughly the points within `depth` below the surface (a third of the shell).
        assert!(want > 600 && want < 1400, "{want}");
    }
}
