//! Placing a garment made elsewhere on the body: which way is up, which way it faces, how high it sits
//! and (when the user allows it) what size it is, all from how its surface lies against the body.
//!
//! Why not landmark rules per garment kind (collar to the neck, waistband to the waist): a garment's
//! landmarks are design choices (a low rise, a boat neck, a cropped hem), while its surface follows the
//! body it was made on wherever it touches or nearly touches it: shoulders, chest, seat, thighs. So:
//! 1. candidates: the up axis (Y, Z, or the one given) × four facings (the front turned to +Z, −Z, ±X);
//! 2. each is centred on the body's mid-plane and torso and scanned in height in 2 cm steps, scored by
//!    the trimmed mean distance to the body (the nearest 70 % of a sample of its vertices: sleeves in
//!    another pose and a hem that hangs free are the far tail, not evidence against a placement);
//! 3. the best height is refined by point-to-plane steps (translation and a small turn about the
//!    vertical) that make the gap even: each vertex's signed gap minus the median gap is the residual;
//! 4. the lowest score wins; the runner-up's score is kept, so the report can say how clear the choice
//!    of facing was (front and back of a garment differ by the chest, the seat and the neckline).
//!
//! Scale (only with `allow_scale`, as garments are made for a size): a garment rests on the body it
//! was made on (a top on the shoulders, trousers at the waistband), so its nearest few percent lie at
//! about the cloth's thickness from it. The scale is found by bisection over 0.8–1.25 (the step-3 fit
//! at each) so that they do on ours: a garment made for a larger avatar stands off everywhere, one for
//! a smaller goes into the body. (Making the gap most even instead chose 1.19 for a garment 6 % too
//! large: a larger garment's gap is also more even, relative to the body's curvature.)

use std::f32::consts::FRAC_PI_2;

use glam::{Quat, Vec3};

use crate::garment::foreign::surface::{BodySurface, trimmed_mean};
use crate::garment::foreign::units::UpAxis;
use crate::garment::parts::Landmarks;

/// The share of the nearest sample points that scores a placement.
const KEEP: f32 = 0.7;
/// Sample sizes of the height scan and of the refinement.
const SCAN_SAMPLE: usize = 400;
const REFINE_SAMPLE: usize = 2000;
/// A placement whose trimmed mean distance is beyond this is no placement (metres).
pub const MAX_SCORE: f32 = 0.04;
/// Scales the search may choose.
pub const SCALE_RANGE: (f32, f32) = (0.8, 1.25);

#[derive(Clone, Copy, Debug, Default)]
pub struct PlaceOptions {
    /// The file's up axis; `None` tries both.
    pub up: Option<UpAxis>,
    pub allow_scale: bool,
}

/// How a garment (file axes, metres) maps onto the body: `p ↦ R_y(yaw) · s · (up(p) − centre) + translation`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    pub up: UpAxis,
    /// Turn about the vertical after the up-axis conversion, radians: the garment's front to +Z.
    pub yaw: f32,
    pub scale: f32,
    /// The garment's bounding-box centre (Y up, metres) that the turn and the scale are about.
    pub centre: Vec3,
    /// Where that centre goes on the body, metres.
    pub translation: Vec3,
    /// Trimmed mean distance to the body, metres.
    pub score: f32,
    /// The best score of the placements facing another way (`INFINITY` when only one was tried).
    pub runner_up: f32,
}

impl Placement {
    /// A vertex (metres, file axes) on the body.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        Quat::from_rotation_y(self.yaw) * ((self.up.to_y_up(p) - self.centre) * self.scale) + self.translation
    }

    pub fn apply_all(&self, v: &[Vec3]) -> Vec<Vec3> {
        v.iter().map(|&p| self.apply(p)).collect()
    }

    /// The file direction the garment's front had (the one turned to the body's front, +Z).
    pub fn front_in_file(&self) -> Vec3 {
        self.up.from_y_up(Quat::from_rotation_y(-self.yaw) * Vec3::Z)
    }

    /// The facing, as the file axis the front pointed along (`+Z`, `-X`, ...) or an angle.
    pub fn front_name(&self) -> String {
        let d = self.front_in_file();
        for (axis, name) in [(Vec3::X, "X"), (Vec3::Y, "Y"), (Vec3::Z, "Z")] {
            let c = d.dot(axis);
            if c > 0.985 {
                return format!("+{name}");
            }
            if c < -0.985 {
                return format!("-{name}");
            }
        }
        format!("({:.2}, {:.2}, {:.2})", d.x, d.y, d.z)
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlaceError {
    #[error(
        "cannot place the garment on the body: at its best (up {up}, front along {front}) its vertices lie {mean_mm:.0} mm from the body on average (need under {:.0} mm); is it a garment for a human body, in the units and axes given?",
        MAX_SCORE * 1e3
    )]
    NoPlacement {
        up: &'static str,
        front: String,
        mean_mm: f32,
    },
}

/// Every `n / k`-th vertex, `k` at most.
fn sample(v: &[Vec3], k: usize) -> Vec<Vec3> {
    let step = (v.len() / k.max(1)).max(1);
    v.iter().step_by(step).copied().collect()
}

fn bbox(v: &[Vec3]) -> (Vec3, Vec3) {
    v.iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(l, h), p| (l.min(*p), h.max(*p)))
}

/// Trimmed mean distance of `p` [N] to the body.
fn score(body: &BodySurface, p: impl Iterator<Item = Vec3>) -> f32 {
    let mut d: Vec<f32> = p.map(|q| body.distance(q)).collect();
    trimmed_mean(&mut d, KEEP)
}

/// Find the placement of `vertices` (metres, file axes) on the best of `bodies` (the body in the poses
/// the garment may have been made in: a T-pose garment placed on an A-pose body would slide down until
/// its sleeves lie on the hanging arms); `landmarks` are the rest body's joints. Returns the placement
/// and which body it is on.
pub fn place(
    vertices: &[Vec3],
    bodies: &[BodySurface],
    landmarks: &Landmarks,
    opts: &PlaceOptions,
) -> Result<(Placement, usize), PlaceError> {
    let body = &bodies[0];
    let ups: Vec<UpAxis> = match opts.up {
        Some(u) => vec![u],
        None => vec![UpAxis::Y, UpAxis::Z],
    };
    // The torso's depth centre (z) between hips and shoulders, where every garment's middle is.
    let torso: Vec<&Vec3> = body
        .vertices
        .iter()
        .filter(|p| p.y > landmarks.hips.y && p.y < landmarks.shoulder[0].y && p.x.abs() < 0.12)
        .collect();
    let (zlo, zhi) = torso
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), p| (l.min(p.z), h.max(p.z)));
    let torso_z = if torso.is_empty() { 0.0 } else { 0.5 * (zlo + zhi) };
    let (_, body_hi) = bbox(body.vertices);
    // (placement, body, how uneven its gap is): the trimmed mean finds the height, the evenness of the
    // gap tells front from back (a garment worn back to front has its chest over the shoulder blades:
    // about as near the body on average, but not evenly).
    let mut candidates: Vec<(Placement, usize, f32)> = Vec::new();
    for (bi, body) in bodies.iter().enumerate() {
        for &up in &ups {
            let y_up: Vec<Vec3> = vertices.iter().map(|&p| up.to_y_up(p)).collect();
            let (lo, hi) = bbox(&y_up);
            let centre = 0.5 * (lo + hi);
            let scan = sample(vertices, SCAN_SAMPLE);
            for q in 0..4 {
                let mut p = Placement {
                    up,
                    yaw: q as f32 * FRAC_PI_2,
                    scale: 1.0,
                    centre,
                    translation: Vec3::ZERO,
                    score: f32::INFINITY,
                    runner_up: f32::INFINITY,
                };
                // The garment's top after the turn, relative to its centre.
                let top = vertices.iter().map(|&v| p.apply(v).y).fold(f32::NEG_INFINITY, f32::max);
                let mut best = (f32::INFINITY, 0.0f32);
                let mut y_top = landmarks.hip[0].y - 0.15;
                while y_top <= body_hi.y + 0.1 {
                    p.translation = Vec3::new(0.0, y_top - top, torso_z);
                    let s = score(body, scan.iter().map(|&v| p.apply(v)));
                    if s < best.0 {
                        best = (s, y_top);
                    }
                    y_top += 0.02;
                }
                p.translation = Vec3::new(0.0, best.1 - top, torso_z);
                let p = refine(&p, vertices, body, 6);
                candidates.push((p, bi, unevenness(&p, vertices, body)));
            }
        }
    }
    let (best, bi, uneven) = candidates
        .iter()
        .copied()
        .min_by(|a, b| a.2.total_cmp(&b.2))
        .expect("at least one candidate");
    let runner_up = candidates
        .iter()
        .filter(|c| (c.0.yaw - best.yaw).abs() > 0.5 || c.0.up != best.up)
        .map(|c| c.2)
        .fold(f32::INFINITY, f32::min);
    let runner_up = best.score + (runner_up - uneven);
    let mut best = Placement { runner_up, ..best };
    if opts.allow_scale {
        best = fit_scale(&best, vertices, &bodies[bi]);
    }
    if best.score > MAX_SCORE {
        return Err(PlaceError::NoPlacement {
            up: best.up.name(),
            front: best.front_name(),
            mean_mm: best.score * 1e3,
        });
    }
    Ok((best, bi))
}

/// Point-to-plane steps that even out the gap (module doc, step 3): `iterations` of a 4-unknown least
/// squares (translation, turn about the vertical through the placed centre). The result's score is
/// measured on the same sample.
pub fn refine(p: &Placement, vertices: &[Vec3], body: &BodySurface, iterations: usize) -> Placement {
    let pts = sample(vertices, REFINE_SAMPLE);
    let mut p = *p;
    for _ in 0..iterations {
        let mut rows: Vec<(f32, Vec3, f32, f32)> = pts
            .iter()
            .filter_map(|&v| {
                let x = p.apply(v);
                let h = body.closest(x)?;
                // d(gap)/d(turn): the normal's component along the point's turning direction.
                let lever = Vec3::Y.cross(x - p.translation);
                Some((h.distance.abs(), h.normal, h.normal.dot(lever), h.distance))
            })
            .collect();
        if rows.len() < 8 {
            break;
        }
        let k = ((rows.len() as f32 * KEEP) as usize).max(8).min(rows.len());
        rows.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
        let rows = &rows[..k];
        let mut gaps: Vec<f32> = rows.iter().map(|r| r.3).collect();
        let mid = gaps.len() / 2;
        let median = *gaps.select_nth_unstable_by(mid, f32::total_cmp).1;
        // Normal equations (JᵀJ + λI) δ = −Jᵀ r, f64; λ keeps a tube's free slide along its axis small.
        let mut a = [0f64; 16];
        let mut b = [0f64; 4];
        for &(_, n, turn, d) in rows {
            let j = [n.x as f64, n.y as f64, n.z as f64, turn as f64];
            let r = (d - median) as f64;
            for u in 0..4 {
                for w in 0..4 {
                    a[u * 4 + w] += j[u] * j[w];
                }
                b[u] -= j[u] * r;
            }
        }
        for u in 0..4 {
            a[u * 4 + u] += 1e-2 * k as f64 * if u == 3 { 0.01 } else { 0.1 };
        }
        let Some(x) = crate::linalg::cholesky_solve(&a, &b, 4) else {
            break;
        };
        // At most 3 cm and 5° a step: the least squares is linear only near the current placement.
        let dt = Vec3::new(x[0] as f32, x[1] as f32, x[2] as f32);
        p.translation += dt.clamp_length_max(0.03);
        p.yaw += (x[3] as f32).clamp(-0.09, 0.09);
    }
    p.score = score(body, pts.iter().map(|&v| p.apply(v)));
    p
}

/// How uneven the gap of placement `p` is (module doc: scale), on the refinement sample.
pub fn unevenness(p: &Placement, vertices: &[Vec3], body: &BodySurface) -> f32 {
    let pts = sample(vertices, REFINE_SAMPLE);
    let mut d: Vec<f32> = pts
        .iter()
        .filter_map(|&v| body.closest(p.apply(v)).map(|h| h.distance))
        .collect();
    if d.len() < 8 {
        return f32::INFINITY;
    }
    d.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    d.truncate(((d.len() as f32 * KEEP) as usize).max(8));
    let mut s = d.clone();
    let mid = s.len() / 2;
    let median = *s.select_nth_unstable_by(mid, f32::total_cmp).1;
    d.iter().map(|&g| (g - median).abs() + 2.0 * (-g).max(0.0)).sum::<f32>() / d.len() as f32
}

/// The nearest share of a garment that rests on the body (shoulders, waistband), and the gap it rests
/// at after the even-gap refinement (metres). Calibrated on the built-in regular garments, whose
/// nearest 3 % lie 6–8 mm off the body once refined (the 4 mm clearance, the shoulders' 6 mm ease, and
/// the lift an even gap gives); a garment that rests tighter (knitwear) comes out a little large, one
/// that rests looser (a coat) a little small, by about 1 % per 1.3 mm.
pub const CONTACT_SHARE: f32 = 0.03;
pub const CONTACT_GAP: f32 = 0.007;

/// The `CONTACT_SHARE` percentile of the signed gap of placement `p` (inside the body: negative).
pub fn contact_gap(p: &Placement, vertices: &[Vec3], body: &BodySurface) -> f32 {
    let pts = sample(vertices, REFINE_SAMPLE);
    let mut d: Vec<f32> = pts
        .iter()
        .filter_map(|&v| body.closest(p.apply(v)).map(|h| h.distance))
        .collect();
    if d.is_empty() {
        return f32::INFINITY;
    }
    let k = ((d.len() as f32 * CONTACT_SHARE) as usize).min(d.len() - 1);
    *d.select_nth_unstable_by(k, f32::total_cmp).1
}

/// The scale at which the garment rests on the body as it rested on the avatar it was made on: its
/// nearest [`CONTACT_SHARE`] at [`CONTACT_GAP`] (module doc). The contact gap grows with the scale, so
/// bisection finds it; the placement is refined at each scale tried.
pub fn fit_scale(p: &Placement, vertices: &[Vec3], body: &BodySurface) -> Placement {
    let at = |s: f32| {
        let q = refine(&Placement { scale: s, ..*p }, vertices, body, 6);
        (contact_gap(&q, vertices, body), q)
    };
    let (mut a, mut b) = SCALE_RANGE;
    let mut best = at(p.scale.clamp(a, b)).1;
    for _ in 0..16 {
        let m = 0.5 * (a + b);
        let (g, q) = at(m);
        best = q;
        if g > CONTACT_GAP {
            b = m;
        } else {
            a = m;
        }
    }
    Placement {
        runner_up: p.runner_up,
        ..best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `p ↦ R_y(yaw) · s · (up(p) − centre) + translation`, worked by hand: a Z-up file point
    /// (1, 2, 3) is (1, 3, −2) with Y up; less the centre (1, 1, 0) it is (0, 2, −2); scaled by 1.5,
    /// (0, 3, −3); a quarter turn about +Y takes (x, y, z) to (z, y, −x): (−3, 3, 0); placed at
    /// (0.5, 1, 0.25): (−2.5, 4, 0.25). (A placement that multiplied the translation in passed the
    /// fitting tests: cargo-mutants, session 24.)
    #[test]
    fn a_placement_turns_scales_and_moves_as_its_formula_says() {
        let pl = Placement {
            up: UpAxis::Z,
            yaw: std::f32::consts::FRAC_PI_2,
            scale: 1.5,
            centre: Vec3::new(1.0, 1.0, 0.0),
            translation: Vec3::new(0.5, 1.0, 0.25),
            score: 0.0,
            runner_up: f32::INFINITY,
        };
        let got = pl.apply(Vec3::new(1.0, 2.0, 3.0));
        assert!(got.distance(Vec3::new(-2.5, 4.0, 0.25)) < 1e-5, "{got}");
        assert_eq!(pl.apply_all(&[Vec3::new(1.0, 2.0, 3.0)]), vec![got]);
    }
}
