//! Mesh repair for garments exported by other tools, before anything else reads them.
//!
//! What exporters commonly do, and what is done about it:
//! - split vertices along UV seams and between pattern pieces (OBJ from most tools, MD's per-panel
//!   export): coincident vertices are welded (within a millionth of the mesh's size);
//! - leave zero-area or repeated triangles: dropped;
//! - add small separate pieces (a label, a button, a loose pocket): dropped when the largest piece holds
//!   [`MIN_MAIN_SHARE`] of the area, else the mesh is refused (two sleeves and a body that were never
//!   sewn are not a garment we can fit);
//! - non-manifold edges (three or more triangles on one edge: a seam sewn twice, inner layers): refused,
//!   naming the edge and where it is, since no automatic choice of which faces to drop is safe.
//!
//! Every change is counted in a [`RepairReport`], which `drape garment fit` prints.

use std::collections::HashMap;

use glam::Vec3;

use crate::garment::mesh::{CornerUv, components};

/// The share of the surface area the largest piece must hold for the others to be dropped.
pub const MIN_MAIN_SHARE: f32 = 0.95;

/// What [`repair`] changed.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct RepairReport {
    /// Vertices merged into a coincident one.
    pub welded: usize,
    /// Triangles dropped for a repeated corner or zero area.
    pub degenerate: usize,
    /// Triangles dropped as exact repeats of another.
    pub duplicate: usize,
    /// Separate pieces dropped, and their share of the surface area (0..1).
    pub pieces_dropped: usize,
    pub area_dropped: f32,
    /// Vertices no triangle uses, dropped.
    pub unused: usize,
}

impl RepairReport {
    pub fn is_clean(&self) -> bool {
        *self == RepairReport::default()
    }
}

impl std::fmt::Display for RepairReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_clean() {
            return f.write_str("none needed");
        }
        let mut parts = vec![];
        if self.welded > 0 {
            parts.push(format!("welded {} coincident vertices", self.welded));
        }
        if self.degenerate > 0 {
            parts.push(format!("dropped {} degenerate triangles", self.degenerate));
        }
        if self.duplicate > 0 {
            parts.push(format!("dropped {} repeated triangles", self.duplicate));
        }
        if self.pieces_dropped > 0 {
            parts.push(format!(
                "dropped {} separate piece(s) with {:.2}% of the area",
                self.pieces_dropped,
                self.area_dropped * 100.0
            ));
        }
        if self.unused > 0 {
            parts.push(format!("dropped {} unused vertices", self.unused));
        }
        f.write_str(&parts.join(", "))
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RepairError {
    #[error("the mesh has no triangles")]
    Empty,
    #[error("vertex {vertex} is not finite")]
    NotFinite { vertex: usize },
    #[error(
        "the mesh is non-manifold: the edge between vertices {a} and {b} (near {at}, file units) is shared by {faces} triangles; a cloth surface has at most 2 on an edge (remove inner layers or doubled seams)"
    )]
    NonManifold { a: u32, b: u32, faces: usize, at: Vec3 },
    #[error(
        "the mesh is {pieces} separate pieces and the largest holds only {:.0}% of the area (need {:.0}%): sew or merge the pattern pieces into one mesh before export",
        largest * 100.0, MIN_MAIN_SHARE * 100.0
    )]
    Disconnected { pieces: usize, largest: f32 },
}

/// A repaired mesh.
#[derive(Clone, Debug)]
pub struct Repaired {
    pub vertices: Vec<Vec3>,
    pub faces: Vec<[u32; 3]>,
    pub uv: Option<CornerUv>,
    pub report: RepairReport,
}

/// Repair `vertices` [V] and `faces` [F] (with per-corner `uv` [3F] kept along with their faces).
pub fn repair(vertices: &[Vec3], faces: &[[u32; 3]], uv: Option<&CornerUv>) -> Result<Repaired, RepairError> {
    if let Some(v) = vertices.iter().position(|p| !p.is_finite()) {
        return Err(RepairError::NotFinite { vertex: v });
    }
    let mut report = RepairReport::default();
    let size = super::units::extent(vertices).max(1e-12);
    // Weld: every vertex joins the first earlier vertex within `eps` (a hash grid of `eps` cells).
    let eps = size * 1e-6;
    let key = |p: Vec3| (p / eps).floor().as_ivec3().to_array();
    let mut grid: HashMap<[i32; 3], Vec<u32>> = HashMap::new();
    let mut rep: Vec<u32> = Vec::with_capacity(vertices.len());
    for (i, &p) in vertices.iter().enumerate() {
        let k = key(p);
        let mut found = None;
        'search: for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(list) = grid.get(&[k[0] + dx, k[1] + dy, k[2] + dz])
                        && let Some(&j) = list.iter().find(|&&j| vertices[j as usize].distance(p) <= eps)
                    {
                        found = Some(j);
                        break 'search;
                    }
                }
            }
        }
        match found {
            Some(j) => {
                rep.push(j);
                report.welded += 1;
            }
            None => {
                rep.push(i as u32);
                grid.entry(k).or_default().push(i as u32);
            }
        }
    }
    // Faces on the welded vertices; drop degenerate and repeated ones (with their corner UVs).
    let area = |f: &[u32; 3]| {
        let [a, b, c] = f.map(|i| vertices[i as usize]);
        0.5 * (b - a).cross(c - a).length()
    };
    let min_area = (size * 1e-7) * (size * 1e-7);
    let mut seen = std::collections::HashSet::new();
    let mut kept: Vec<usize> = Vec::with_capacity(faces.len());
    let mut new_faces: Vec<[u32; 3]> = Vec::with_capacity(faces.len());
    for (fi, f) in faces.iter().enumerate() {
        if f.iter().any(|&i| i as usize >= vertices.len()) {
            report.degenerate += 1;
            continue;
        }
        let g = f.map(|i| rep[i as usize]);
        if g[0] == g[1] || g[1] == g[2] || g[0] == g[2] || area(&g) <= min_area {
            report.degenerate += 1;
            continue;
        }
        let mut s = g;
        s.sort_unstable();
        if !seen.insert(s) {
            report.duplicate += 1;
            continue;
        }
        kept.push(fi);
        new_faces.push(g);
    }
    if new_faces.is_empty() {
        return Err(RepairError::Empty);
    }
    // Non-manifold edges: refused (the lowest edge named, so the message is stable).
    let mut edges: HashMap<(u32, u32), usize> = HashMap::with_capacity(new_faces.len() * 3);
    for f in &new_faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    if let Some((&(a, b), &n)) = edges.iter().filter(|e| *e.1 > 2).min_by_key(|e| *e.0) {
        return Err(RepairError::NonManifold {
            a,
            b,
            faces: n,
            at: (vertices[a as usize] + vertices[b as usize]) * 0.5,
        });
    }
    // Pieces by area: keep the largest when it holds nearly all of it.
    let (comp, n) = components(vertices.len(), &new_faces);
    if n > 1 {
        let mut piece_area = vec![0f32; n];
        for f in &new_faces {
            piece_area[comp[f[0] as usize] as usize] += area(f);
        }
        let total: f32 = piece_area.iter().sum();
        let (big, big_area) = piece_area
            .iter()
            .copied()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .expect("n > 1");
        let share = big_area / total.max(1e-30);
        if share < MIN_MAIN_SHARE {
            return Err(RepairError::Disconnected {
                pieces: n,
                largest: share,
            });
        }
        report.pieces_dropped = n - 1;
        report.area_dropped = 1.0 - share;
        let keep: Vec<bool> = new_faces.iter().map(|f| comp[f[0] as usize] as usize == big).collect();
        let mut k = keep.iter();
        kept.retain(|_| *k.next().expect("aligned"));
        let mut k = keep.iter();
        new_faces.retain(|_| *k.next().expect("aligned"));
    }
    // Compact: only the vertices the faces use, in their original order.
    let mut used = vec![false; vertices.len()];
    new_faces.iter().flatten().for_each(|&i| used[i as usize] = true);
    let mut remap = vec![u32::MAX; vertices.len()];
    let mut out_v = Vec::new();
    for (i, &u) in used.iter().enumerate() {
        if u {
            remap[i] = out_v.len() as u32;
            out_v.push(vertices[i]);
        }
    }
    report.unused = vertices.len() - report.welded - out_v.len();
    let out_f = new_faces.iter().map(|f| f.map(|i| remap[i as usize])).collect();
    let out_uv = uv.filter(|u| u.indices.len() == 3 * faces.len()).map(|u| CornerUv {
        values: u.values.clone(),
        indices: kept
            .iter()
            .flat_map(|&fi| u.indices[3 * fi..3 * fi + 3].iter().copied())
            .collect(),
    });
    Ok(Repaired {
        vertices: out_v,
        faces: out_f,
        uv: out_uv,
        report,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two quads side by side, each with its own copy of the shared edge's vertices (a UV seam split).
    fn split_strip() -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let v = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(2.0, 1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
        ];
        let f = vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]];
        (v, f)
    }

    #[test]
    fn seams_weld_and_the_report_counts_them() {
        let (v, f) = split_strip();
        let r = repair(&v, &f, None).unwrap();
        assert_eq!(r.vertices.len(), 6);
        assert_eq!(r.report.welded, 2);
        assert_eq!(components(r.vertices.len(), &r.faces).1, 1);
        assert_eq!(r.report.to_string(), "welded 2 coincident vertices");
    }

    #[test]
    fn a_small_piece_is_dropped_and_a_big_one_refused() {
        let (mut v, mut f) = split_strip();
        // A 1 cm² label far away: 0.5 % of the area.
        let b = v.len() as u32;
        v.extend([
            Vec3::new(5.0, 5.0, 5.0),
            Vec3::new(5.1, 5.0, 5.0),
            Vec3::new(5.0, 5.1, 5.0),
        ]);
        f.push([b, b + 1, b + 2]);
        let uv = CornerUv {
            values: vec![glam::Vec2::ZERO],
            indices: vec![0; 3 * f.len()],
        };
        let r = repair(&v, &f, Some(&uv)).unwrap();
        assert_eq!((r.report.pieces_dropped, r.faces.len()), (1, 4));
        assert_eq!(r.uv.unwrap().indices.len(), 12);
        assert!(r.report.area_dropped > 0.002 && r.report.area_dropped < 0.003);
        // A second strip as large as the first: two garments, not one.
        let (v2, f2) = split_strip();
        let mut v = v2.clone();
        v.extend(v2.iter().map(|p| *p + Vec3::Z * 3.0));
        let mut f = f2.clone();
        f.extend(f2.iter().map(|t| t.map(|i| i + 8)));
        let e = repair(&v, &f, None).unwrap_err();
        assert_eq!(
            e,
            RepairError::Disconnected {
                pieces: 2,
                largest: 0.5
            }
        );
    }

    #[test]
    fn non_manifold_edges_are_named_and_degenerate_faces_dropped() {
        let (mut v, mut f) = split_strip();
        v.push(Vec3::new(0.5, 0.5, 1.0));
        f.push([0, 2, 8]);
        let e = repair(&v, &f, None).unwrap_err();
        assert!(
            matches!(
                e,
                RepairError::NonManifold {
                    a: 0,
                    b: 2,
                    faces: 3,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("vertices 0 and 2"), "{e}");
        let (v, mut f) = split_strip();
        f.push([0, 0, 1]);
        f.push([0, 1, 2]);
        let r = repair(&v, &f, None).unwrap();
        assert_eq!((r.report.degenerate, r.report.duplicate), (1, 1));
        assert_eq!(repair(&v, &[], None).unwrap_err(), RepairError::Empty);
    }
}
