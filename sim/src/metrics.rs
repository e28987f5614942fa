//! Quality figures of a simulated frame: strain against the template, penetration of the body.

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
    // Only the body near the cloth matters: hash the triangles that reach the cloth's box.
    let (lo, hi) = points
        .iter()
        .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(l, h), p| {
            (l.min(*p), h.max(*p))
        });
    let sweep = collider.sweep_within(frame, frame, depth, lo, hi);
    let inside = points
        .iter()
        .filter(|&&p| sweep.closest(p, 0.0).is_some_and(|c| c.distance < 0.0))
        .count();
    let (mean_strain, max_strain) = edge_strain(points, links);
    ClothQuality {
        inside_percent: 100.0 * inside as f32 / points.len().max(1) as f32,
        mean_strain,
        max_strain,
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
