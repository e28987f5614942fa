//! Garments on the body topology (DESIGN.md §2): garment vertex `i` is vertex `vertices[i]` of a body
//! topology (the mask M), with its own rest position in canonical space (β = 0, rest pose).
//!
//! - [`template`]: built-in garments made procedurally from body regions, for any shape.
//! - [`register`]: a user's garment OBJ registered onto the body topology.
//! - [`skirt`]: the legs-merged topology for skirts and dresses, and [`model_for`], the rule that picks
//!   the skirt or the non-skirt model.
//! - [`file`]: a garment on disk: an OBJ of its rest positions plus a JSON mask.

pub mod ease;
pub mod file;
pub mod foreign;
pub mod mesh;
pub mod parts;
pub mod register;
pub mod skirt;
pub mod template;
pub mod topology;

use glam::Vec3;

pub use ease::{Ease, Fit};
pub use template::{GarmentKind, GarmentParams};
pub use topology::{SkinBinding, Topology, TopologyKind};

/// A garment registered on a body topology.
#[derive(Clone, Debug, PartialEq)]
pub struct Garment {
    pub name: String,
    /// The built-in kind it was made as; `None` for a registered user garment.
    pub kind: Option<GarmentKind>,
    pub topology: TopologyKind,
    /// [N] topology vertex of each garment vertex (the mask M as an index list, ascending).
    pub vertices: Vec<u32>,
    /// [N] rest positions in canonical space (β = 0, rest pose), metres.
    pub rest: Vec<Vec3>,
    /// [F] triangles over garment vertices, CCW from outside.
    pub faces: Vec<[u32; 3]>,
    /// [F] the topology face each garment face is (the UV atlas assigns faces to front or back).
    pub topology_faces: Vec<u32>,
}

impl Garment {
    pub fn num_vertices(&self) -> usize {
        self.vertices.len()
    }

    /// [V_topology] the mask M as 0/1.
    pub fn mask(&self, topology_vertices: usize) -> Vec<bool> {
        let mut m = vec![false; topology_vertices];
        self.vertices.iter().for_each(|&v| m[v as usize] = true);
        m
    }

    /// [N] garment-vertex offsets from the topology's rest surface (looseness), metres.
    pub fn offsets(&self, topo: &Topology) -> Vec<Vec3> {
        self.vertices
            .iter()
            .zip(&self.rest)
            .map(|(&v, p)| *p - topo.rest[v as usize])
            .collect()
    }

    /// [N] rest positions for a body shape: `G_c + [β·B]^M`.
    pub fn shaped(&self, topo: &Topology, betas: &[f32]) -> Vec<Vec3> {
        let d = topo.binding.subset(&self.vertices).shape_offsets(betas);
        self.rest.iter().zip(d).map(|(p, d)| *p + d).collect()
    }
}

/// Build a garment from a vertex mask over a topology: its faces are the topology faces with all three
/// corners in the mask, kept to the largest connected piece; `rest` gives the position of every
/// topology vertex (only masked ones are read).
pub fn from_mask(name: &str, kind: Option<GarmentKind>, topo: &Topology, mask: &[bool], rest: &[Vec3]) -> Garment {
    let tf: Vec<u32> = (0..topo.faces.len() as u32)
        .filter(|&f| topo.faces[f as usize].iter().all(|&v| mask[v as usize]))
        .collect();
    let faces: Vec<[u32; 3]> = tf.iter().map(|&f| topo.faces[f as usize]).collect();
    // Keep the largest connected piece: a threshold can leave a few stray triangles.
    let (comp, n) = mesh::components(topo.rest.len(), &faces);
    let mut size = vec![0usize; n];
    faces.iter().for_each(|f| size[comp[f[0] as usize] as usize] += 1);
    let big = (0..n).max_by_key(|&c| size[c]).unwrap_or(0) as u32;
    let keep: Vec<usize> = (0..faces.len())
        .filter(|&i| comp[faces[i][0] as usize] == big)
        .collect();
    let mut local = vec![u32::MAX; topo.rest.len()];
    let mut vertices: Vec<u32> = keep.iter().flat_map(|&i| faces[i]).collect();
    vertices.sort_unstable();
    vertices.dedup();
    for (i, &v) in vertices.iter().enumerate() {
        local[v as usize] = i as u32;
    }
    Garment {
        name: name.to_string(),
        kind,
        topology: topo.kind,
        rest: vertices.iter().map(|&v| rest[v as usize]).collect(),
        faces: keep.iter().map(|&i| faces[i].map(|v| local[v as usize])).collect(),
        topology_faces: keep.iter().map(|&i| tf[i]).collect(),
        vertices,
    }
}

/// Which model drapes a garment (DESIGN.md §2): skirts and dresses use the legs-merged topology and
/// the skirt model, everything else the body topology and the non-skirt model.
pub fn model_for(g: &Garment) -> TopologyKind {
    g.topology
}

/// The crotch height of the β = 0 body: the lowest point of its mid-plane (|x| < 1 cm); below it the
/// mid-plane is the gap between the legs.
pub fn crotch_height(model: &crate::model::BodyModel) -> f32 {
    model
        .template
        .iter()
        .filter(|p| p.x.abs() < 0.01 && p.y > 0.3)
        .map(|p| p.y)
        .fold(f32::INFINITY, f32::min)
}

/// The rule for a user's garment before registration: a garment is skirt-like when it hangs across the
/// gap between the legs, i.e. some of its surface lies between the thighs, below the crotch and in front
/// of or behind no leg (the body's mid-plane x ≈ 0 crossed below the crotch).
pub fn is_skirt_like(vertices: &[Vec3], faces: &[[u32; 3]], crotch_y: f32, ankle_y: f32) -> bool {
    // An edge that crosses x = 0 below the crotch (by more than 3 cm) bridges the legs; trousers and
    // shorts never do, since each leg tube stays on its own side.
    let below = crotch_y - 0.03;
    faces.iter().any(|f| {
        (0..3).any(|k| {
            let (a, b) = (vertices[f[k] as usize], vertices[f[(k + 1) % 3] as usize]);
            if (a.x > 0.0) == (b.x > 0.0) {
                return false;
            }
            let t = a.x / (a.x - b.x);
            let y = a.y + (b.y - a.y) * t;
            y < below && y > ankle_y
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One triangle, crotch at 0.8 m, ankles at 0.1 m. Its edge from (−0.3, 0.5) to (0.1, 0.9)
    /// crosses the mid-plane three quarters of the way along, at y = 0.8: above the crotch's 3 cm
    /// margin, although one end lies far below it; the edge back from (0.1, 0.9) crosses at 0.91.
    /// So it is not skirt-like, and only the crossing's interpolation says so (a crossing taken at
    /// the wrong fraction lands at 0.38 and calls it a skirt: cargo-mutants, session 24).
    #[test]
    fn an_edge_bridges_the_legs_only_where_it_crosses_below_the_crotch() {
        let (crotch, ankle) = (0.8, 0.1);
        let tri = |a: [f32; 2], b: [f32; 2], c: [f32; 2]| [a, b, c].map(|[x, y]| Vec3::new(x, y, 0.0)).to_vec();
        let above = tri([-0.3, 0.5], [0.1, 0.9], [-0.35, 0.95]);
        assert!(!is_skirt_like(&above, &[[0, 1, 2]], crotch, ankle));
        // The same shape lowered 0.2 m: the first crossing at 0.6, between the thighs.
        let below = tri([-0.3, 0.3], [0.1, 0.7], [-0.35, 0.75]);
        assert!(is_skirt_like(&below, &[[0, 1, 2]], crotch, ankle));
        // Lowered 0.9 m: both crossings (−0.1 and 0.01) below the ankles, where no leg gap is.
        let feet = tri([-0.3, -0.4], [0.1, 0.0], [-0.35, 0.05]);
        assert!(!is_skirt_like(&feet, &[[0, 1, 2]], crotch, ankle));
    }
}
