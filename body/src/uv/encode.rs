//! One frame's UV images (DESIGN.md §2): unposed garment xyz, template garment xyz, posed body xyz (in
//! canonical space, global orientation removed), garment surface normals xyz — each `[512, 256, 3]`
//! with the garment's (or, for the body, the atlas's) mask.

use glam::Vec3;

use crate::garment::mesh::vertex_normals;
use crate::garment::{Garment, Topology, from_mask};
use crate::model::BodyModel;
use crate::skin::BodyPose;
use crate::unpose::GarmentFrame;
use crate::uv::atlas::{HEIGHT, WIDTH};
use crate::uv::{RasterPlan, UvAtlas, UvImage};

/// The condition and target images of one frame, named as written to disk.
pub struct EncodedFrame {
    pub images: Vec<(&'static str, UvImage)>,
    /// [N] the garment in canonical space (unposed, unshaped), metres.
    pub unposed: Vec<Vec3>,
    /// [N] the posed garment in world space, metres.
    pub posed: Vec<Vec3>,
}

fn flat(v: &[Vec3]) -> Vec<f32> {
    v.iter().flat_map(|p| p.to_array()).collect()
}

/// The pseudo-garment covering every atlas face of a topology (the body condition image's support).
pub fn whole_topology(topo: &Topology) -> Garment {
    let mask: Vec<bool> = topo.parts.iter().map(|p| p.in_atlas()).collect();
    from_mask("body", None, topo, &mask, &topo.rest)
}

/// Encode `g` on a body posed by `pose` with shape `betas`. With no draped garment at hand, the posed
/// garment is the template skinned with the body (what the pyramid starts from); `posed` overrides it.
pub fn encode_frame(
    model: &BodyModel,
    topo: &Topology,
    atlas: &UvAtlas,
    g: &Garment,
    betas: &[f32],
    pose: &BodyPose,
    posed: Option<&[Vec3]>,
) -> EncodedFrame {
    let binding = topo.binding.subset(&g.vertices);
    let frame = GarmentFrame::new(model, &binding, betas, pose);
    let posed: Vec<Vec3> = posed.map_or_else(|| frame.skin(&g.rest), <[Vec3]>::to_vec);
    let unposed = frame.unpose(&posed);
    let plan = RasterPlan::new(atlas, g, HEIGHT, WIDTH);
    let normals = vertex_normals(&unposed, &g.faces);
    let body = whole_topology(topo);
    let bframe = GarmentFrame::new(model, &topo.binding.subset(&body.vertices), betas, pose);
    let body_posed = bframe.skin_canonical(&body.rest);
    let bplan = RasterPlan::new(atlas, &body, HEIGHT, WIDTH);
    let images = vec![
        ("garment_unposed", plan.rasterize(&flat(&unposed), 3)),
        ("garment_template", plan.rasterize(&flat(&g.rest), 3)),
        ("body_posed", bplan.rasterize(&flat(&body_posed), 3)),
        ("garment_normals", plan.rasterize(&flat(&normals), 3)),
    ];
    EncodedFrame { images, unposed, posed }
}
