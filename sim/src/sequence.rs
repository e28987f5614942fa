//! Simulating a garment over a motion sequence: the ground-truth generator.
//!
//! 1. Start: the garment template sits on the body in its rest pose (canonical space, the shape's rest
//!    positions). The first frame's global orientation and translation are applied to both rigidly
//!    (skinning is linear in the root transform, `drape_body::canonical`), so the settle never drags the
//!    cloth across the room.
//! 2. Settle: the body's joint rotations blend from rest to the first frame (smoothstep-eased slerp) over
//!    [`SequenceConfig::blend_seconds`], then hold the first frame for [`SequenceConfig::hold_seconds`]
//!    while the cloth comes to rest under gravity. Nothing is output while settling.
//! 3. Motion: one simulation step per motion frame, at the motion's frame rate; each step's result is one
//!    output frame: the garment's vertices in template order (the registered vertices on the body
//!    topology), so frames feed a data set directly.
//!
//! After every step (settle and motion), cloth found inside the body deeper than the substeps' collision
//! queries reach is pushed back out ([`crate::repair`]); the same query gives the frame's inside share.
//!
//! Waistbands: bottoms, skirts and the (strapless) dress would slide off a body that only pushes; their
//! top boundary loop is carried kinematically by skinning it with the body, as an elastic band is held in
//! place by its tension, and the cloth below hangs from it with long-range tethers ([`crate::tether`]).
//! Tops get the same for their neckline: the templates' necklines sit 4–5 cm below the neck joint, wide
//! enough to slip over a sloped shoulder, and a t-shirt left to hang on contact and friction alone slid off
//! the shoulders in the settle (frictionless it fell clear of the body; with the fabric's friction it
//! still ended at the hips before the backflip's first frame). A collar held where the shoulders hold it
//! is what a real neckline does.
//!
//! [`GarmentSim`] is a stepper (one body pose in, one frame out), so a caller streams any number of frames
//! with constant memory; [`MotionFrames`] is the same as an iterator over a retargeted motion.

use std::ops::Range;
use std::sync::Arc;

use drape_body::garment::{Garment, SkinBinding, Topology};
use drape_body::retarget::{RetargetError, Retargeter};
use drape_body::unpose::GarmentFrame;
use drape_body::{BodyModel, BodyPose};
use drape_formats::motion::Motion;
use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use crate::cloth::{ClothMesh, Link};
use crate::collider::{Collider, ColliderFrame};
use crate::fabric::Fabric;
use crate::metrics::{ClothQuality, Surface, edge_strain, near_triangles};
use crate::repair;
use crate::solver::{SimConfig, SimError, Simulator, StepStats};

#[derive(Debug, thiserror::Error)]
pub enum SequenceError {
    #[error("garment `{garment}`: {source}")]
    Cloth {
        garment: String,
        #[source]
        source: SimError,
    },
    #[error("garment `{garment}`, {phase} step {step}: {source}")]
    Step {
        garment: String,
        /// "settle" or "frame".
        phase: &'static str,
        step: usize,
        #[source]
        source: SimError,
    },
    #[error("garment `{garment}` is on the {garment_topology} topology, but the topology given is {given}")]
    Topology {
        garment: String,
        garment_topology: &'static str,
        given: &'static str,
    },
    #[error("garment `{garment}`: vertex {vertex} refers to topology vertex {topology_vertex}, past its {len}")]
    Mask {
        garment: String,
        vertex: usize,
        topology_vertex: u32,
        len: usize,
    },
    #[error("body pose has {got} joint rotations, the body model {want}")]
    Pose { got: usize, want: usize },
    #[error("invalid frame rate {fps} frames/s")]
    Fps { fps: f32 },
    #[error(transparent)]
    Retarget(#[from] RetargetError),
    #[error("{}: frames {}..{} are outside its {frames} frames", path.display(), range.start, range.end)]
    Frames {
        path: std::path::PathBuf,
        range: Range<usize>,
        frames: usize,
    },
}

/// Which vertices are carried by the body instead of simulated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Waistband {
    /// Built-in garments: the top boundary loop (the waistband of bottoms and skirts, the dress's top
    /// edge, the neckline of tops); user garments: none.
    #[default]
    Auto,
    /// Always the top boundary loop.
    Top,
    None,
}

/// How a sequence is simulated.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SequenceConfig {
    pub sim: SimConfig,
    /// Seconds over which the body blends from its rest pose to the first frame.
    pub blend_seconds: f32,
    /// Seconds the first frame is held before it is output, for the cloth to come to rest.
    pub hold_seconds: f32,
    /// How deep below the body surface the end-of-step repair ([`crate::repair`]) and the inside
    /// check look, metres.
    pub quality_depth: f32,
    pub waistband: Waistband,
    /// Friction while settling, as a fraction of the fabric's, for garments carried by a waistband. Low,
    /// so the cloth slides out of the compression the blend-in presses into it (static friction would
    /// freeze it there); the band holds the garment up meanwhile. Garments without a band settle with the
    /// fabric's own friction, the only thing that holds them on the body.
    pub settle_friction: f32,
}

impl Default for SequenceConfig {
    fn default() -> Self {
        Self {
            sim: SimConfig::default(),
            blend_seconds: 0.6,
            hold_seconds: 0.8,
            quality_depth: 0.05,
            waistband: Waistband::Auto,
            settle_friction: 0.0,
        }
    }
}

/// One output frame.
#[derive(Clone, Debug)]
pub struct SimFrame {
    /// Output frame index, from 0.
    pub index: usize,
    /// [N] garment vertices in template order, metres (world space of the motion).
    pub garment: Vec<Vec3>,
    /// [V] the posed body, metres.
    pub body: Vec<Vec3>,
    pub quality: ClothQuality,
    pub stats: StepStats,
}

/// Running totals of quality over a sequence.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct SequenceQuality {
    pub frames: usize,
    /// Mean over frames of the share of garment vertices inside the body, percent.
    pub mean_inside_percent: f32,
    /// The worst frame's share inside, percent.
    pub max_inside_percent: f32,
    /// Mean over frames of the mean edge strain (fraction, 0.01 = 1 %).
    pub mean_strain: f32,
    /// Largest edge strain of any edge in any frame.
    pub max_strain: f32,
    /// Mean substeps per frame.
    pub mean_substeps: f32,
    /// Mean over frames of the mean edge strain of the template glued to the skinned body (see
    /// [`GarmentSim::glued`]): the strain the body's own deformation forces on a garment that cannot
    /// slide, to read `mean_strain` against.
    #[serde(default)]
    pub mean_glued_strain: f32,
}

impl SequenceQuality {
    pub fn add(&mut self, q: &ClothQuality, substeps: u32) {
        let n = self.frames as f32;
        let avg = |old: f32, new: f32| (old * n + new) / (n + 1.0);
        self.mean_glued_strain = avg(self.mean_glued_strain, q.glued_strain);
        self.mean_inside_percent = avg(self.mean_inside_percent, q.inside_percent);
        self.mean_strain = avg(self.mean_strain, q.mean_strain);
        self.mean_substeps = avg(self.mean_substeps, substeps as f32);
        self.max_inside_percent = self.max_inside_percent.max(q.inside_percent);
        self.max_strain = self.max_strain.max(q.max_strain);
        self.frames += 1;
    }
}

/// One garment being simulated on one body: feed it body poses, one per output frame.
pub struct GarmentSim {
    model: Arc<BodyModel>,
    betas: Vec<f32>,
    name: String,
    config: SequenceConfig,
    dt: f32,
    collider: Collider,
    sim: Simulator,
    /// The body at the end of the last step.
    body: Option<ColliderFrame>,
    /// Carried vertices (garment indices): each goes where [`GarmentSim::glued`] puts it.
    band: Vec<u32>,
    /// Every garment vertex's binding rows and canonical rest position, for [`GarmentSim::glued`].
    binding: SkinBinding,
    rest: Vec<Vec3>,
    /// [N] the template glued to the body at the last step's pose, metres: the band's targets and the
    /// frame's strain reference, skinned once per step.
    glued: Vec<Vec3>,
    /// Output frames so far.
    frames: usize,
    /// Cloth vertices inside the body after the last step's repair.
    inside: usize,
    /// [N] each garment vertex's neighbours along the stretch links.
    neighbours: Vec<Vec<u32>>,
    rest_joints0: Vec3,
}

impl GarmentSim {
    /// A garment on `topology` (the one it was made or registered on) for a body of shape `betas`, stepped
    /// at `fps` frames per second.
    pub fn new(
        model: Arc<BodyModel>,
        topology: &Topology,
        garment: &Garment,
        betas: &[f32],
        fabric: &Fabric,
        fps: f32,
        config: SequenceConfig,
    ) -> Result<Self, SequenceError> {
        if !(fps.is_finite() && fps > 0.0) {
            return Err(SequenceError::Fps { fps });
        }
        if topology.kind != garment.topology {
            return Err(SequenceError::Topology {
                garment: garment.name.clone(),
                garment_topology: garment.topology.name(),
                given: topology.kind.name(),
            });
        }
        if let Some((vertex, &topology_vertex)) = garment
            .vertices
            .iter()
            .enumerate()
            .find(|(_, v)| **v as usize >= topology.binding.len())
        {
            return Err(SequenceError::Mask {
                garment: garment.name.clone(),
                vertex,
                topology_vertex,
                len: topology.binding.len(),
            });
        }
        let cloth_err = |source| SequenceError::Cloth {
            garment: garment.name.clone(),
            source,
        };
        // The template in this body's shape: the strain reference and the starting state.
        let rest = garment.shaped(topology, betas);
        let mesh = ClothMesh::new(rest.clone(), garment.faces.clone()).map_err(|e| cloth_err(e.into()))?;
        let mut sim = Simulator::new(&mesh, fabric, config.sim.clone()).map_err(cloth_err)?;
        let carry = match config.waistband {
            Waistband::Top => true,
            Waistband::None => false,
            Waistband::Auto => garment.kind.is_some(),
        };
        let band = if carry {
            top_boundary_loop(&rest, &garment.faces)
        } else {
            vec![]
        };
        for &i in &band {
            sim.pin(i as usize);
        }
        let binding = topology.binding.subset(&garment.vertices);
        let collider = Collider::new(model.faces.clone(), model.num_vertices());
        let mut neighbours = vec![Vec::new(); garment.num_vertices()];
        for l in sim.stretch_links() {
            neighbours[l.a as usize].push(l.b);
            neighbours[l.b as usize].push(l.a);
        }
        let rest_joints0 = model.joints(betas)[0];
        Ok(Self {
            model,
            betas: betas.to_vec(),
            name: garment.name.clone(),
            config,
            dt: 1.0 / fps,
            collider,
            sim,
            body: None,
            band,
            binding,
            rest: garment.rest.clone(),
            glued: Vec::new(),
            frames: 0,
            inside: 0,
            neighbours,
            rest_joints0,
        })
    }

    /// Simulate on `threads` threads (1: the caller's). Frames do not depend on it.
    pub fn set_threads(&mut self, threads: usize) -> Result<(), SequenceError> {
        self.sim.set_threads(threads).map_err(|source| SequenceError::Cloth {
            garment: self.name.clone(),
            source,
        })
    }

    /// The stretch links at template length (for strain metrics).
    pub fn links(&self) -> &[Link] {
        self.sim.stretch_links()
    }

    /// The garment vertices carried by the body (the waistband), in garment order.
    pub fn carried(&self) -> &[u32] {
        &self.band
    }

    /// The body model the garment is simulated on.
    pub fn model(&self) -> &BodyModel {
        &self.model
    }

    /// The body's collider topology.
    pub fn collider(&self) -> &Collider {
        &self.collider
    }

    /// [N] the template glued to the body at `pose`: every vertex skinned with the body as the
    /// waistband is, metres. Not a simulation: the reference for what the body's own deformation (linear
    /// blend skinning stretches the skin at hips and shoulders) forces on a garment that cannot slide.
    pub fn glued(&self, pose: &BodyPose) -> Vec<Vec3> {
        GarmentFrame::new(&self.model, &self.binding, &self.betas, pose).skin(&self.rest)
    }

    /// Simulate up to the body pose of the next output frame and return that frame. The first call
    /// settles from the rest pose first.
    pub fn advance(&mut self, pose: &BodyPose) -> Result<SimFrame, SequenceError> {
        let want = self.model.num_joints();
        if pose.rotations.len() != want {
            return Err(SequenceError::Pose {
                got: pose.rotations.len(),
                want,
            });
        }
        let last = if self.body.is_none() {
            self.settle(pose)?
        } else {
            self.step_to(pose, "frame", self.frames)?
        };
        let (mean_strain, max_strain) = edge_strain(self.sim.positions(), self.sim.stretch_links());
        let q = ClothQuality {
            inside_percent: 100.0 * self.inside as f32 / self.sim.positions().len().max(1) as f32,
            mean_strain,
            max_strain,
            glued_strain: edge_strain(&self.glued, self.sim.stretch_links()).0,
        };
        let body = self.body.as_ref().expect("stepped");
        let frame = SimFrame {
            index: self.frames,
            garment: self.sim.positions().to_vec(),
            body: body.points.clone(),
            quality: q,
            stats: last,
        };
        self.frames += 1;
        Ok(frame)
    }

    fn settle(&mut self, target: &BodyPose) -> Result<StepStats, SequenceError> {
        // Rigidly place the template and the rest body at the first frame's root transform.
        let (root_rot, trans, root) = (target.rotations[0], target.trans, self.rest_joints0);
        let place = |p: Vec3| root_rot * (p - root) + root + trans;
        let start: Vec<Vec3> = self.sim.positions().iter().map(|&p| place(p)).collect();
        self.sim
            .set_state(&start, None)
            .map_err(|source| self.step_error("settle", 0, source))?;
        let mut pose = target.clone();
        pose.rotations[1..].iter_mut().for_each(|q| *q = Quat::IDENTITY);
        self.body = Some(self.body_frame(&pose));
        let blend = (self.config.blend_seconds / self.dt).ceil() as usize;
        let hold = (self.config.hold_seconds / self.dt).ceil() as usize;
        let mut stats = StepStats::default();
        if !self.band.is_empty() {
            self.sim.set_friction_scale(self.config.settle_friction);
        }
        for k in 1..=blend + hold {
            let s = (k as f32 / blend.max(1) as f32).min(1.0);
            // Smoothstep: the body starts and ends the blend at rest, so the cloth is not jerked.
            let s = s * s * (3.0 - 2.0 * s);
            for (j, q) in pose.rotations.iter_mut().enumerate().skip(1) {
                *q = Quat::IDENTITY.slerp(target.rotations[j], s);
            }
            stats = self.step_to(&pose, "settle", k)?;
        }
        self.sim.set_friction_scale(1.0);
        if blend + hold == 0 {
            let body = self.body_frame(target);
            self.inside = self.repair(&body);
            self.body = Some(body);
            self.glued = self.glued(target);
        }
        Ok(stats)
    }

    fn step_error(&self, phase: &'static str, step: usize, source: SimError) -> SequenceError {
        SequenceError::Step {
            garment: self.name.clone(),
            phase,
            step,
            source,
        }
    }

    fn body_frame(&self, pose: &BodyPose) -> ColliderFrame {
        let posed = self.model.pose(&self.betas, pose);
        self.collider
            .frame(posed.vertices)
            .expect("the body model's own vertex count")
    }

    /// One step of `dt` while the body moves from its last pose to `pose`.
    fn step_to(&mut self, pose: &BodyPose, phase: &'static str, step: usize) -> Result<StepStats, SequenceError> {
        let next = self.body_frame(pose);
        self.glued = self.glued(pose);
        if !self.band.is_empty() {
            let targets: Vec<(u32, Vec3)> = self.band.iter().map(|&i| (i, self.glued[i as usize])).collect();
            self.sim
                .move_pinned(&targets)
                .map_err(|source| self.step_error(phase, step, source))?;
        }
        let from = self.body.take().expect("a body frame before stepping");
        let stats = self
            .sim
            .step(self.dt, Some((&self.collider, &from, &next)))
            .map_err(|source| self.step_error(phase, step, source))?;
        self.inside = self.repair(&next);
        self.body = Some(next);
        Ok(stats)
    }

    /// Push the cloth out of the body where it went in deeper than the substeps' collision queries look
    /// ([`crate::repair`]), looking [`SequenceConfig::quality_depth`] deep, and return how many vertices
    /// are still inside after it: pinned ones, pushes refused because they would tear the cloth, and
    /// vertices pushed out of one limb into another that overlaps it (the body intersects itself).
    fn repair(&mut self, body: &ColliderFrame) -> usize {
        let depth = self.config.quality_depth;
        let near = near_triangles(self.sim.positions(), &self.collider, body, depth);
        let surface = Surface::new(body, &near, depth);
        let (pushes, mut still) = repair::plan(
            self.sim.positions(),
            &self.neighbours,
            &surface,
            self.config.sim.thickness,
            self.sim.pool(),
        );
        for (i, to, normal) in pushes {
            let inside_again = surface.signed(to).is_some_and(|c| c.distance < 0.0);
            if !self.sim.push_out(i, to, normal) || inside_again {
                still += 1;
            }
        }
        still
    }
}

/// The top boundary loop of a mesh: the boundary component (loop of edges with one face) with the
/// highest mean height. Empty for a closed mesh.
pub fn top_boundary_loop(points: &[Vec3], faces: &[[u32; 3]]) -> Vec<u32> {
    let mut count = std::collections::HashMap::<(u32, u32), u32>::new();
    for f in faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            *count.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let boundary: Vec<(u32, u32)> = count.into_iter().filter(|&(_, c)| c == 1).map(|(e, _)| e).collect();
    // Union-find over boundary vertices: each loop is one component.
    let mut parent: Vec<u32> = (0..points.len() as u32).collect();
    fn find(parent: &mut [u32], mut i: u32) -> u32 {
        while parent[i as usize] != i {
            parent[i as usize] = parent[parent[i as usize] as usize];
            i = parent[i as usize];
        }
        i
    }
    for &(a, b) in &boundary {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        parent[ra as usize] = rb;
    }
    let mut on: Vec<u32> = boundary.iter().flat_map(|&(a, b)| [a, b]).collect();
    on.sort_unstable();
    on.dedup();
    let mut loops = std::collections::BTreeMap::<u32, Vec<u32>>::new();
    for &v in &on {
        let r = find(&mut parent, v);
        loops.entry(r).or_default().push(v);
    }
    let mean_y = |l: &Vec<u32>| l.iter().map(|&i| points[i as usize].y).sum::<f32>() / l.len() as f32;
    loops
        .into_values()
        .max_by(|a, b| mean_y(a).total_cmp(&mean_y(b)))
        .unwrap_or_default()
}

/// A garment simulated over frames `range` of a motion: an iterator of [`SimFrame`]s, computed as they are
/// pulled (constant memory).
pub struct MotionFrames<'m> {
    sim: GarmentSim,
    retarget: Retargeter,
    motion: &'m Motion,
    range: Range<usize>,
    next: usize,
    failed: bool,
}

impl<'m> MotionFrames<'m> {
    // Each argument is a distinct input of the run (body, topology, garment, shape, fabric, motion,
    // frames, settings); bundling them would only move the list into a struct literal.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        model: Arc<BodyModel>,
        topology: &Topology,
        garment: &Garment,
        betas: &[f32],
        fabric: &Fabric,
        motion: &'m Motion,
        range: Range<usize>,
        config: SequenceConfig,
    ) -> Result<Self, SequenceError> {
        if range.start >= range.end || range.end > motion.frames() {
            return Err(SequenceError::Frames {
                path: motion.source.clone(),
                range,
                frames: motion.frames(),
            });
        }
        let retarget = Retargeter::new(&model, betas, motion)?;
        let sim = GarmentSim::new(model, topology, garment, betas, fabric, motion.fps, config)?;
        Ok(Self {
            sim,
            retarget,
            motion,
            next: range.start,
            range,
            failed: false,
        })
    }

    pub fn sim(&self) -> &GarmentSim {
        &self.sim
    }

    /// See [`GarmentSim::set_threads`].
    pub fn set_threads(&mut self, threads: usize) -> Result<(), SequenceError> {
        self.sim.set_threads(threads)
    }

    /// Frames left to produce.
    pub fn remaining(&self) -> usize {
        self.range.end - self.next
    }
}

impl Iterator for MotionFrames<'_> {
    type Item = Result<SimFrame, SequenceError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed || self.next >= self.range.end {
            return None;
        }
        let pose = self.retarget.pose(self.motion, self.next);
        self.next += 1;
        let r = self.sim.advance(&pose);
        self.failed = r.is_err();
        Some(r)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        (self.remaining(), Some(self.remaining()))
    }
}
