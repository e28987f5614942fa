//! The second topology, for skirts and dresses: the lower body with the legs merged (DESIGN.md §2).
//!
//! A skirt hangs across the gap between the legs, so it cannot live on the leg surfaces. This topology is
//! a closed tube of `RINGS` rings × `SEGMENTS` vertices from under the arms to the ankles: ring `i` at
//! height `y_i` is the convex hull of the body's torso and leg cross-section there (the hull bridges
//! the legs), sampled at equal angles about its centre and smoothed along the body. Each tube vertex
//! takes its skinning weights and shape blend shapes from the nearest body vertices (inverse-distance
//! blend), so the tube follows the pose and the shape like the body does. Angle 0 faces +Z (front);
//! ±90° are the side seams of the front/back atlas.

use glam::{Vec2, Vec3};

use crate::garment::parts::{BodyParts, Landmarks, MissingJoint, Part};
use crate::garment::topology::{SkinBinding, Topology, TopologyKind};
use crate::model::BodyModel;

/// Rings from the top (under the arms) to the bottom (above the ankles).
pub const RINGS: usize = 112;
/// Vertices per ring; a multiple of 4 so the side seams at ±90° fall on vertices.
pub const SEGMENTS: usize = 96;
/// Body vertices each tube vertex blends its binding from.
const NEIGHBOURS: usize = 8;

/// Vertex index of ring `i`, segment `j` (wrapping).
pub fn vertex(i: usize, j: usize) -> u32 {
    (i * SEGMENTS + j % SEGMENTS) as u32
}

/// Angle of segment `j`, radians in −π..π, 0 = front (+Z), +π/2 = +X.
pub fn angle(j: usize) -> f32 {
    let a = j as f32 / SEGMENTS as f32 * std::f32::consts::TAU;
    if a > std::f32::consts::PI {
        a - std::f32::consts::TAU
    } else {
        a
    }
}

/// Heights of the top and bottom rings for a body's rest joints.
pub fn extent(l: &Landmarks) -> (f32, f32) {
    let top = l.shoulder[0].y.min(l.shoulder[1].y) - 0.12;
    let bottom = l.ankle[0].y.max(l.ankle[1].y) + 0.04;
    (top, bottom)
}

/// Andrew's monotone chain: the convex hull of 2D points, counter-clockwise.
fn convex_hull(mut p: Vec<Vec2>) -> Vec<Vec2> {
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: Vec2, a: Vec2, b: Vec2| (a - o).perp_dot(b - o);
    let mut h: Vec<Vec2> = Vec::with_capacity(p.len() * 2);
    for pass in 0..2 {
        let start = h.len();
        let pts: Box<dyn Iterator<Item = &Vec2>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in pts {
            while h.len() >= start + 2 && cross(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
                h.pop();
            }
            h.push(q);
        }
        h.pop();
    }
    h
}

/// Distance from `c` (inside the hull) along direction `d` to the hull boundary.
fn ray_hull(hull: &[Vec2], c: Vec2, d: Vec2) -> f32 {
    let mut best = 0f32;
    for k in 0..hull.len() {
        let (a, b) = (hull[k], hull[(k + 1) % hull.len()]);
        let e = b - a;
        let den = d.perp_dot(e);
        if den.abs() < 1e-12 {
            continue;
        }
        let t = (a - c).perp_dot(e) / den;
        let s = (a - c).perp_dot(d) / den;
        if t > 0.0 && (-1e-6..=1.0 + 1e-6).contains(&s) {
            best = best.max(t);
        }
    }
    best
}

/// Build the legs-merged topology from a body model (its β = 0 template).
pub fn skirt_topology(model: &BodyModel) -> Result<Topology, MissingJoint> {
    let parts = BodyParts::new(model);
    let joints = model.joints(&[]);
    let l = Landmarks::new(model, &joints)?;
    let (top, bottom) = extent(&l);
    let keep = |p: Part| matches!(p, Part::Torso | Part::LegL | Part::LegR);
    let body: Vec<(Vec3, u32)> = model
        .template
        .iter()
        .enumerate()
        .filter(|(v, _)| keep(parts.part[*v]))
        .map(|(v, p)| (*p, v as u32))
        .collect();
    let slab = (top - bottom) / (RINGS - 1) as f32 * 1.5;
    // radius[i][j], centre[i] (x, z), metres.
    let mut radius = vec![[0f32; SEGMENTS]; RINGS];
    let mut centre = vec![Vec2::ZERO; RINGS];
    for i in 0..RINGS {
        let y = top - (top - bottom) * i as f32 / (RINGS - 1) as f32;
        let pts: Vec<Vec2> = body
            .iter()
            .filter(|(p, _)| (p.y - y).abs() <= slab)
            .map(|(p, _)| Vec2::new(p.x, p.z))
            .collect();
        let hull = convex_hull(pts);
        if hull.len() < 3 {
            continue;
        }
        let (lo, hi) = hull
            .iter()
            .fold((Vec2::splat(f32::MAX), Vec2::splat(f32::MIN)), |(lo, hi), p| {
                (lo.min(*p), hi.max(*p))
            });
        let c = (lo + hi) * 0.5;
        centre[i] = c;
        for (j, r) in radius[i].iter_mut().enumerate() {
            let a = angle(j);
            *r = ray_hull(&hull, c, Vec2::new(a.sin(), a.cos()));
        }
    }
    let raw_radius = radius.clone();
    // Smooth along the body (hull slabs jump where a bony point enters or leaves a slab).
    for _ in 0..6 {
        let (r0, c0) = (radius.clone(), centre.clone());
        for i in 0..RINGS {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(RINGS - 1));
            centre[i] = (c0[a] + c0[i] * 2.0 + c0[b]) * 0.25;
            for j in 0..SEGMENTS {
                let around = (r0[i][(j + SEGMENTS - 1) % SEGMENTS] + r0[i][(j + 1) % SEGMENTS]) * 0.5;
                radius[i][j] = (r0[a][j] + r0[i][j] * 2.0 + r0[b][j]) * 0.25 * 0.75 + around * 0.25;
            }
        }
    }
    // Smoothing must not cut into the body: never inside the raw hull.
    for (r, raw) in radius.iter_mut().zip(&raw_radius) {
        for (a, b) in r.iter_mut().zip(raw) {
            *a = a.max(*b);
        }
    }
    let mut rest = Vec::with_capacity(RINGS * SEGMENTS);
    for i in 0..RINGS {
        let y = top - (top - bottom) * i as f32 / (RINGS - 1) as f32;
        for (j, &r) in radius[i].iter().enumerate() {
            let a = angle(j);
            rest.push(Vec3::new(centre[i].x + r * a.sin(), y, centre[i].y + r * a.cos()));
        }
    }
    let mut faces = Vec::with_capacity((RINGS - 1) * SEGMENTS * 2);
    for i in 0..RINGS - 1 {
        for j in 0..SEGMENTS {
            let (a, b, c, d) = (vertex(i, j), vertex(i, j + 1), vertex(i + 1, j), vertex(i + 1, j + 1));
            faces.push([a, c, b]);
            faces.push([b, c, d]);
        }
    }
    let binding = blend_binding(model, &body, &rest);
    let tparts = rest
        .iter()
        .map(|p| {
            if p.y < l.hip[0].y.min(l.hip[1].y) - 0.05 {
                Part::LegL
            } else {
                Part::Torso
            }
        })
        .collect();
    Ok(Topology {
        kind: TopologyKind::Skirt,
        rest,
        faces,
        parts: tparts,
        binding,
    })
}

/// Inverse-distance blend of the nearest body vertices' skinning weights (top 4 kept) and blend shapes.
fn blend_binding(model: &BodyModel, body: &[(Vec3, u32)], rest: &[Vec3]) -> SkinBinding {
    let src = SkinBinding::from_body(model);
    let (k, b, nj) = (src.per_vertex, src.num_betas, model.num_joints());
    let pdim = src
        .posedirs
        .as_ref()
        .map_or(0, |p| p.len() / model.num_vertices().max(1));
    let mut out = SkinBinding {
        per_vertex: k,
        joints: vec![],
        weights: vec![],
        num_betas: b,
        shapedirs: vec![],
        posedirs: src.posedirs.as_ref().map(|_| vec![]),
    };
    for p in rest {
        let mut near: Vec<(f32, u32)> = body.iter().map(|(q, v)| (q.distance_squared(*p), *v)).collect();
        near.select_nth_unstable_by(NEIGHBOURS, |a, b| a.0.total_cmp(&b.0));
        near.truncate(NEIGHBOURS);
        let w: Vec<f32> = near.iter().map(|(d2, _)| 1.0 / (d2.sqrt() + 1e-3)).collect();
        let wsum: f32 = w.iter().sum();
        let mut dense = vec![0f32; nj];
        let mut sd = vec![0f32; 3 * b];
        let mut pd = vec![0f32; pdim];
        for ((_, v), wi) in near.iter().zip(&w) {
            let (v, wi) = (*v as usize, wi / wsum);
            for s in v * k..(v + 1) * k {
                dense[src.joints[s] as usize] += src.weights[s] * wi;
            }
            for (o, x) in sd.iter_mut().zip(&src.shapedirs[v * 3 * b..(v + 1) * 3 * b]) {
                *o += x * wi;
            }
            if let Some(p) = &src.posedirs {
                for (o, x) in pd.iter_mut().zip(&p[v * pdim..(v + 1) * pdim]) {
                    *o += x * wi;
                }
            }
        }
        let mut idx: Vec<usize> = (0..nj).collect();
        idx.sort_by(|&a, &c| dense[c].total_cmp(&dense[a]));
        let kept: f32 = idx[..k.min(nj)].iter().map(|&j| dense[j]).sum();
        for slot in 0..k {
            match idx.get(slot) {
                Some(&j) if dense[j] > 0.0 => {
                    out.joints.push(j as u16);
                    out.weights.push(dense[j] / kept);
                }
                _ => {
                    out.joints.push(0);
                    out.weights.push(0.0);
                }
            }
        }
        out.shapedirs.extend(sd);
        if let Some(o) = &mut out.posedirs {
            o.extend(pd);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_and_ray() {
        let pts = vec![
            Vec2::new(-1.0, -1.0),
            Vec2::new(1.0, -1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(-1.0, 1.0),
            Vec2::ZERO,
            Vec2::new(0.5, 0.2),
        ];
        let h = convex_hull(pts);
        assert_eq!(h.len(), 4);
        assert!((ray_hull(&h, Vec2::ZERO, Vec2::X) - 1.0).abs() < 1e-6);
        assert!((ray_hull(&h, Vec2::ZERO, Vec2::new(1.0, 1.0).normalize()) - 2f32.sqrt()).abs() < 1e-5);
    }

    #[test]
    fn angles_put_seams_on_vertices() {
        assert_eq!(angle(0), 0.0);
        assert!((angle(SEGMENTS / 4) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        assert!((angle(3 * SEGMENTS / 4) + std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    }
}
