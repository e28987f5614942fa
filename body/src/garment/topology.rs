//! The two body topologies garments live on (DESIGN.md §2): the body mesh itself, and for skirts and
//! dresses a second one with the legs merged ([`crate::garment::skirt`]). Each carries what canonical
//! space needs per vertex: skinning influences and shape (and pose) blend shapes.

use glam::Vec3;

use crate::garment::parts::{BodyParts, Part};
use crate::model::BodyModel;

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TopologyKind {
    /// The body mesh: every garment except skirts and dresses.
    Body,
    /// The legs-merged tube from the chest to the ankles.
    Skirt,
}

impl TopologyKind {
    pub fn name(self) -> &'static str {
        match self {
            TopologyKind::Body => "body",
            TopologyKind::Skirt => "skirt",
        }
    }
}

/// Per-vertex skinning and blend shapes of a topology (or of a garment, a subset of one).
#[derive(Clone, Debug, PartialEq)]
pub struct SkinBinding {
    pub per_vertex: usize,
    /// [N * K] joint indices into the body model's joints.
    pub joints: Vec<u16>,
    /// [N * K] weights, each vertex's summing to 1.
    pub weights: Vec<f32>,
    pub num_betas: usize,
    /// [N * 3 * B] shape blend shapes (SMPL layout), metres per unit β.
    pub shapedirs: Vec<f32>,
    /// [N * 3 * P] pose blend shapes, P = 9 (J − 1), when the body model has them.
    pub posedirs: Option<Vec<f32>>,
}

impl SkinBinding {
    pub fn from_body(model: &BodyModel) -> SkinBinding {
        SkinBinding {
            per_vertex: model.skin.per_vertex,
            joints: model.skin.joints.clone(),
            weights: model.skin.weights.clone(),
            num_betas: model.num_betas,
            shapedirs: model.shapedirs.clone(),
            posedirs: model.posedirs.clone(),
        }
    }

    pub fn len(&self) -> usize {
        self.joints.len() / self.per_vertex.max(1)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The rows of `ids` (garment vertex i = row `ids[i]`).
    pub fn subset(&self, ids: &[u32]) -> SkinBinding {
        let (k, b) = (self.per_vertex, self.num_betas);
        let rows = |src: &[f32], w: usize| -> Vec<f32> {
            ids.iter()
                .flat_map(|&i| src[i as usize * w..(i as usize + 1) * w].iter().copied())
                .collect()
        };
        SkinBinding {
            per_vertex: k,
            joints: ids
                .iter()
                .flat_map(|&i| self.joints[i as usize * k..(i as usize + 1) * k].iter().copied())
                .collect(),
            weights: rows(&self.weights, k),
            num_betas: b,
            shapedirs: rows(&self.shapedirs, 3 * b),
            posedirs: self.posedirs.as_ref().map(|p| {
                let w = p.len() / self.len().max(1);
                rows(p, w)
            }),
        }
    }

    /// [N] shape offsets `[β·B]` of every vertex (missing betas are 0).
    pub fn shape_offsets(&self, betas: &[f32]) -> Vec<Vec3> {
        let b = self.num_betas;
        let nb = betas.len().min(b);
        (0..self.len())
            .map(|v| {
                let mut d = [0f32; 3];
                for (a, da) in d.iter_mut().enumerate() {
                    let row = &self.shapedirs[(v * 3 + a) * b..(v * 3 + a) * b + nb];
                    *da = row.iter().zip(betas).map(|(s, x)| s * x).sum();
                }
                Vec3::from_array(d)
            })
            .collect()
    }
}

/// A body topology: rest vertices at β = 0, faces, per-vertex parts and binding.
#[derive(Clone, Debug)]
pub struct Topology {
    pub kind: TopologyKind,
    /// [V] rest vertices at β = 0, metres.
    pub rest: Vec<Vec3>,
    /// [F] triangles, CCW from outside.
    pub faces: Vec<[u32; 3]>,
    /// [V] body part of each vertex.
    pub parts: Vec<Part>,
    pub binding: SkinBinding,
}

impl Topology {
    /// The body mesh as a garment topology.
    pub fn body(model: &BodyModel) -> Topology {
        Topology {
            kind: TopologyKind::Body,
            rest: model.template.clone(),
            faces: model.faces.clone(),
            parts: BodyParts::new(model).part,
            binding: SkinBinding::from_body(model),
        }
    }

    /// [V] rest vertices for a shape.
    pub fn shaped(&self, betas: &[f32]) -> Vec<Vec3> {
        self.rest
            .iter()
            .zip(self.binding.shape_offsets(betas))
            .map(|(p, d)| *p + d)
            .collect()
    }
}
