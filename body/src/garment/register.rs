//! Registration of a user's garment OBJ (rest pose, on the β = 0 body) onto a body topology, as the paper
//! does: every topology vertex of the garment region takes the closest point of the garment surface
//! (exact point–triangle closest points through a uniform grid), stored as the garment face plus
//! barycentric weights so the garment can be rebuilt from its own mesh in every frame.

use std::collections::HashMap;

use glam::Vec3;

use crate::garment::mesh::{MeshDefect, check_surface};
use crate::garment::{Garment, Topology, from_mask};

/// Where a registered vertex sits on the user's mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Anchor {
    pub face: u32,
    pub bary: [f32; 3],
}

#[derive(Clone, Debug)]
pub struct Registration {
    pub garment: Garment,
    /// [N] the user-mesh point each garment vertex is.
    pub anchors: Vec<Anchor>,
    /// Distance from the user's vertices to the registered garment surface, metres.
    pub error_mean: f32,
    pub error_max: f32,
    /// Fraction of the user's vertices within `fit_tolerance` of the registered surface.
    pub covered: f32,
}

#[derive(Debug, thiserror::Error)]
pub enum RegisterError {
    #[error("garment `{name}`: {defect}")]
    Mesh { name: String, defect: MeshDefect },
    #[error(
        "garment `{name}` does not fit the body: {covered:.0}% of its vertices lie within {tol_mm:.0} mm of the body region it covers (need {need:.0}%); mean distance {mean_mm:.1} mm, max {max_mm:.1} mm. Is it in the rest pose on the default body, in metres?"
    )]
    DoesNotFit {
        name: String,
        covered: f32,
        need: f32,
        tol_mm: f32,
        mean_mm: f32,
        max_mm: f32,
    },
    #[error(
        "garment `{name}` is nowhere within {max_mm:.0} mm of the body (no body vertex is near it); check units (metres) and placement"
    )]
    OffBody { name: String, max_mm: f32 },
}

#[derive(Clone, Copy, Debug)]
pub struct RegisterOptions {
    /// A topology vertex joins the garment when the garment surface is within this distance, metres.
    pub max_distance: f32,
    /// A user vertex counts as represented when the registered surface is within this distance, metres.
    pub fit_tolerance: f32,
    /// Fraction of user vertices that must be represented.
    pub min_covered: f32,
}

impl Default for RegisterOptions {
    fn default() -> Self {
        RegisterOptions {
            max_distance: 0.06,
            fit_tolerance: 0.02,
            min_covered: 0.9,
        }
    }
}

/// Closest point on triangle `abc` to `p` (Ericson, Real-Time Collision Detection §5.1.5) as barycentrics.
pub fn closest_on_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> [f32; 3] {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return [1.0 - v, v, 0.0];
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return [1.0 - w, 0.0, w];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - w, w];
    }
    let den = 1.0 / (va + vb + vc);
    let (v, w) = (vb * den, vc * den);
    [1.0 - v - w, v, w]
}

/// A uniform grid over a triangle mesh for closest-point queries within a radius.
pub struct TriangleGrid<'a> {
    verts: &'a [Vec3],
    faces: &'a [[u32; 3]],
    cell: f32,
    cells: HashMap<[i32; 3], Vec<u32>>,
    /// [F] bounding sphere (centre, radius) of each face: most faces of a cell are rejected by it
    /// without the exact closest-point test.
    spheres: Vec<(Vec3, f32)>,
}

impl<'a> TriangleGrid<'a> {
    pub fn new(verts: &'a [Vec3], faces: &'a [[u32; 3]], cell: f32) -> TriangleGrid<'a> {
        let mut cells: HashMap<[i32; 3], Vec<u32>> = HashMap::new();
        let key = |p: Vec3| (p / cell).floor().as_ivec3().to_array();
        for (f, tri) in faces.iter().enumerate() {
            let [a, b, c] = tri.map(|i| verts[i as usize]);
            let (lo, hi) = (key(a.min(b).min(c)), key(a.max(b).max(c)));
            for x in lo[0]..=hi[0] {
                for y in lo[1]..=hi[1] {
                    for z in lo[2]..=hi[2] {
                        cells.entry([x, y, z]).or_default().push(f as u32);
                    }
                }
            }
        }
        let spheres = faces
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| verts[i as usize]);
                let centre = (a + b + c) / 3.0;
                (
                    centre,
                    centre.distance(a).max(centre.distance(b)).max(centre.distance(c)),
                )
            })
            .collect();
        TriangleGrid {
            verts,
            faces,
            cell,
            cells,
            spheres,
        }
    }

    /// The closest surface point within `radius` (≤ the cell size): (face, barycentrics, distance).
    pub fn closest(&self, p: Vec3, radius: f32) -> Option<(u32, [f32; 3], f32)> {
        let k = (p / self.cell).floor().as_ivec3();
        let mut best: Option<(u32, [f32; 3], f32)> = None;
        // The point's own cell first: its faces usually give a close bound that rejects the rest.
        let own = std::iter::once([0, 0, 0]);
        let around = (-1..=1)
            .flat_map(|dx| (-1..=1).flat_map(move |dy| (-1..=1).map(move |dz| [dx, dy, dz])))
            .filter(|d| *d != [0, 0, 0]);
        for [dx, dy, dz] in own.chain(around) {
            let Some(list) = self.cells.get(&[k.x + dx, k.y + dy, k.z + dz]) else {
                continue;
            };
            for &f in list {
                let bound = best.map_or(radius, |b| b.2.min(radius));
                let (c, r) = self.spheres[f as usize];
                if p.distance(c) - r > bound {
                    continue;
                }
                let [a, b, c] = self.faces[f as usize].map(|i| self.verts[i as usize]);
                let w = closest_on_triangle(p, a, b, c);
                let d = p.distance(a * w[0] + b * w[1] + c * w[2]);
                if d <= radius && best.is_none_or(|x| d < x.2) {
                    best = Some((f, w, d));
                }
            }
        }
        best
    }
}

/// Register a user's garment mesh (rest pose, metres, on the β = 0 body) onto `topo`.
pub fn register(
    name: &str,
    verts: &[Vec3],
    faces: &[[u32; 3]],
    topo: &Topology,
    opts: &RegisterOptions,
) -> Result<Registration, RegisterError> {
    check_surface(verts, faces).map_err(|defect| RegisterError::Mesh {
        name: name.into(),
        defect,
    })?;
    let grid = TriangleGrid::new(verts, faces, opts.max_distance);
    let mut mask = vec![false; topo.rest.len()];
    let mut rest = vec![Vec3::ZERO; topo.rest.len()];
    let mut anchor = vec![None; topo.rest.len()];
    for (v, p) in topo.rest.iter().enumerate() {
        if !topo.parts[v].in_atlas() {
            continue;
        }
        if let Some((f, w, _)) = grid.closest(*p, opts.max_distance) {
            let [a, b, c] = faces[f as usize].map(|i| verts[i as usize]);
            mask[v] = true;
            rest[v] = a * w[0] + b * w[1] + c * w[2];
            anchor[v] = Some(Anchor { face: f, bary: w });
        }
    }
    let g = from_mask(name, None, topo, &mask, &rest);
    if g.faces.len() < 8 {
        return Err(RegisterError::OffBody {
            name: name.into(),
            max_mm: opts.max_distance * 1e3,
        });
    }
    // Registration error: how far each user vertex is from the registered surface.
    let rgrid = TriangleGrid::new(&g.rest, &g.faces, opts.max_distance);
    let far = opts.max_distance;
    let d: Vec<f32> = verts
        .iter()
        .map(|p| rgrid.closest(*p, far).map_or(far, |x| x.2))
        .collect();
    let mean = d.iter().sum::<f32>() / d.len() as f32;
    let max = d.iter().copied().fold(0.0, f32::max);
    let covered = d.iter().filter(|x| **x <= opts.fit_tolerance).count() as f32 / d.len() as f32;
    if covered < opts.min_covered {
        return Err(RegisterError::DoesNotFit {
            name: name.into(),
            covered: covered * 100.0,
            need: opts.min_covered * 100.0,
            tol_mm: opts.fit_tolerance * 1e3,
            mean_mm: mean * 1e3,
            max_mm: max * 1e3,
        });
    }
    let anchors = g
        .vertices
        .iter()
        .map(|&v| anchor[v as usize].expect("masked vertices have anchors"))
        .collect();
    Ok(Registration {
        garment: g,
        anchors,
        error_mean: mean,
        error_max: max,
        covered,
    })
}

impl Registration {
    /// Rebuild the garment's vertices from the user mesh's vertices in another frame.
    pub fn rebuild(&self, user_verts: &[Vec3], user_faces: &[[u32; 3]]) -> Vec<Vec3> {
        self.anchors
            .iter()
            .map(|a| {
                let [p, q, r] = user_faces[a.face as usize].map(|i| user_verts[i as usize]);
                p * a.bary[0] + q * a.bary[1] + r * a.bary[2]
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_point_regions() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        let at = |w: [f32; 3]| a * w[0] + b * w[1] + c * w[2];
        assert!(
            (at(closest_on_triangle(Vec3::new(0.2, 0.2, 1.0), a, b, c)) - Vec3::new(0.2, 0.2, 0.0)).length() < 1e-6
        );
        assert!((at(closest_on_triangle(Vec3::new(-1.0, -1.0, 0.0), a, b, c)) - a).length() < 1e-6);
        assert!(
            (at(closest_on_triangle(Vec3::new(0.5, -1.0, 0.3), a, b, c)) - Vec3::new(0.5, 0.0, 0.0)).length() < 1e-6
        );
        assert!(
            (at(closest_on_triangle(Vec3::new(1.0, 1.0, 0.0), a, b, c)) - Vec3::new(0.5, 0.5, 0.0)).length() < 1e-6
        );
    }
}
