//! Fitting a garment made elsewhere onto the default body (`drape garment fit`, issue 21).
//!
//! 1. Units and axes from the mesh's size (`drape_body::garment::foreign::units`), in milliseconds and
//!    before anything else: a mesh no unit makes garment-sized is refused here.
//! 2. Placement on the rest body: up axis, facing, height (`foreign::place`).
//! 3. The pose it was made in, from its sleeves (`foreign::pose`); the body posed to match, the
//!    placement refined on the posed body, and with `allow_scale` its size fitted there. A size the
//!    user knows (`avatar_height`, the height of the avatar it was made on) is applied before all of
//!    this instead: the fitted size assumes the garment rests on the body somewhere (shoulders or a
//!    waistband), which a strapless dress does not (see `foreign::place`).
//! 4. The simulator settles the cloth on the posed body: collision, no gravity, a gentle pull toward the
//!    body (an acceleration along the body's inward normal wherever the gap exceeds the garment's
//!    median gap, [`FitOptions::pull_ramp`]), damping high, for [`FitOptions::steps`] steps or until it stops moving.
//!    Where the cloth has slack the pull takes it up and the gap evens out; where it is taut, stretch
//!    holds it (a garment keeps its size: a pull of 1 m/s² on 150 g/m² cotton around a 15 cm torso
//!    strains it by 10⁻⁵). Cloth that starts inside the body (a sleeve in a slightly different pose, an
//!    avatar slimmer than ours) is pushed out first and the stretch pulls its neighbours along.
//! 5. Inverse skinning to the rest pose: each garment vertex takes the skinning weights of the closest
//!    posed-body point (its triangle's corners blended by the barycentrics), smoothed over the garment
//!    mesh so neighbours never unpose with different bones, and is unposed in closed form
//!    (`drape_body::unpose`). Vertices the unposing leaves inside the rest body are pushed out.
//! 6. Registration on the body topology as for any rest-pose garment (`garment::register`; skirts and
//!    dresses on the skirt topology by the existing rule).
//!
//! The result carries the meshes of each phase, for the before/after preview.

use std::path::PathBuf;
use std::time::Instant;

use drape_body::garment::foreign::place::{self, PlaceOptions, Placement};
use drape_body::garment::foreign::pose::{ArmPose, PoseChoice, arm_pose, raised, sleeve_openings};
use drape_body::garment::foreign::surface::BodySurface;
use drape_body::garment::foreign::units::{self, Units, UpAxis};
use drape_body::garment::foreign::{ForeignMesh, PlaceError, RepairReport, UnitsError};
use drape_body::garment::mesh::CornerUv;
use drape_body::garment::parts::{Landmarks, MissingJoint};
use drape_body::garment::register::{self, RegisterError, Registration};
use drape_body::garment::{SkinBinding, Topology, TopologyKind};
use drape_body::preview::{PreviewMesh, contact_sheet_meshes};
use drape_body::unpose::GarmentFrame;
use drape_body::{BodyModel, BodyPose};
use drape_formats::preview::ContactSheet;
use glam::{Quat, Vec3};
use serde::Serialize;

use crate::cloth::ClothMesh;
use crate::collider::Collider;
use crate::fabric::Fabric;
use crate::metrics::{Surface, near_triangles};
use crate::solver::{SimConfig, SimError, Simulator};

#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("{}: units: {source}", path.display())]
    Units {
        path: PathBuf,
        #[source]
        source: UnitsError,
    },
    #[error("{}: {source}", path.display())]
    Place {
        path: PathBuf,
        #[source]
        source: PlaceError,
    },
    #[error("{}: the fitting simulation failed: {source}", path.display())]
    Sim {
        path: PathBuf,
        #[source]
        source: SimError,
    },
    #[error("{}: after fitting: {source}", path.display())]
    Register {
        path: PathBuf,
        #[source]
        source: RegisterError,
    },
    #[error(transparent)]
    Joint(#[from] MissingJoint),
    #[error(
        "an avatar {avatar_m:.3} m tall would scale the garment by {scale:.3} onto the {body_m:.3} m default body; \
         only {lo:.2}-{hi:.2} is fitted by scale (a garment made for a body that different needs remaking)",
        lo = place::SCALE_RANGE.0, hi = place::SCALE_RANGE.1
    )]
    AvatarHeight { avatar_m: f32, body_m: f32, scale: f32 },
    #[error("the avatar's height and a fitted size exclude each other (one says what size it is)")]
    AvatarAndScale,
}

/// The height of `model`'s rest body (soles to the top of the head), metres.
pub fn body_height(model: &BodyModel) -> f32 {
    let (lo, hi) = model
        .template
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), p| (l.min(p.y), h.max(p.y)));
    hi - lo
}

/// The scale that brings a garment made on an avatar `avatar_m` tall onto `model` (checked against
/// the range a fit accepts; milliseconds, so it is checked before any heavy work).
pub fn avatar_scale(model: &BodyModel, avatar_m: f32) -> Result<f32, FitError> {
    let body_m = body_height(model);
    let scale = body_m / avatar_m;
    let (lo, hi) = place::SCALE_RANGE;
    if !(lo..=hi).contains(&scale) {
        return Err(FitError::AvatarHeight {
            avatar_m,
            body_m,
            scale,
        });
    }
    Ok(scale)
}

/// How a garment is fitted.
#[derive(Clone, Debug)]
pub struct FitOptions {
    /// `None`: from the mesh's size.
    pub units: Option<Units>,
    /// `None`: tried both ways.
    pub up: Option<UpAxis>,
    pub pose: PoseChoice,
    /// Fit the garment's size (uniform scale) too; off by default, as garments are made for a size.
    pub allow_scale: bool,
    /// The height of the avatar the garment was made on, metres: its size is then known (our body's
    /// height over this) and applied as exactly as the units are; excludes `allow_scale`.
    pub avatar_height: Option<f32>,
    /// Most simulation steps of 1/30 s.
    pub steps: usize,
    /// The pull toward the body, m/s².
    pub pull: f32,
    /// The pull grows from none at the garment's median gap (the ease it was made with, measured as
    /// placed) to all of it this much further out, metres: cloth standing off more than the rest of
    /// the garment is drawn in, cloth at its ease is left where it is (pulling everything in took up
    /// the ease of a t-shirt's hem, 8 mm from the original against 3.6 mm without the pull).
    pub pull_ramp: f32,
    /// Solver threads.
    pub threads: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            units: None,
            up: None,
            pose: PoseChoice::Auto,
            allow_scale: false,
            avatar_height: None,
            steps: 45,
            pull: 1.0,
            pull_ramp: 0.01,
            threads: 1,
        }
    }
}

/// Progress of a fit, for a progress bar.
#[derive(Clone, Copy, Debug)]
pub enum FitProgress {
    Phase(&'static str),
    Step { done: usize, total: usize },
}

/// The gap between garment and body, over the vertices within 15 cm of it.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct GapStats {
    pub mean_mm: f32,
    pub max_mm: f32,
    /// Vertices inside the body, percent of all.
    pub inside_percent: f32,
    /// Vertices more than 15 cm from the body (not in the mean), percent of all.
    pub far_percent: f32,
}

/// What `drape garment fit` reports.
#[derive(Clone, Debug, Serialize)]
pub struct FitReport {
    pub file: String,
    pub vertices: usize,
    pub faces: usize,
    pub repair: RepairReport,
    pub units: &'static str,
    pub units_given: bool,
    pub up: &'static str,
    pub up_given: bool,
    /// The file axis the garment's front pointed along.
    pub front_in_file: String,
    /// How much better (mm of trimmed mean distance) the facing chosen fits than the best other one.
    pub facing_margin_mm: f32,
    /// The scale applied: the given avatar's, or the fitted one, or 1.
    pub scale: f32,
    pub scale_allowed: bool,
    /// The avatar's height given, metres (`scale` is then our body's height over it).
    pub avatar_height_m: Option<f32>,
    pub pose: &'static str,
    pub pose_choice: PoseChoice,
    /// Each sleeve's direction (left, right), degrees below horizontal; `None`: no sleeve.
    pub sleeve_deg: [Option<f32>; 2],
    /// The body's upper arms as posed to match, degrees below horizontal (rest: 48°).
    pub arm_deg: [f32; 2],
    /// On the posed body, before and after the simulation.
    pub gap_before: GapStats,
    pub gap_after: GapStats,
    pub sim_steps: usize,
    /// Vertices the unposing left inside the rest body and that were pushed out.
    pub pushed_out: usize,
    pub topology: &'static str,
    pub registration_mean_mm: f32,
    pub registration_max_mm: f32,
    pub registration_covered_percent: f32,
    pub seconds: FitSeconds,
}

#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct FitSeconds {
    pub place: f32,
    pub simulate: f32,
    pub unpose: f32,
    pub register: f32,
    pub total: f32,
}

/// A fitted garment and what it took.
pub struct FitOutput {
    pub registration: Registration,
    pub topology: Topology,
    /// [V] the user's mesh in the rest pose on the default body, metres (what was registered).
    pub unposed: Vec<Vec3>,
    pub faces: Vec<[u32; 3]>,
    /// The mesh's own UVs, per corner of `faces`.
    pub uv: Option<CornerUv>,
    pub report: FitReport,
    pub placement: Placement,
    pub arms: ArmPose,
    pub pose: BodyPose,
    /// [V] the garment as placed on the posed body, and after the simulation, metres.
    pub placed: Vec<Vec3>,
    pub fitted: Vec<Vec3>,
    /// [V_body] the posed body.
    pub posed_body: Vec<Vec3>,
}

/// Check the units of `mesh` (milliseconds): the first thing a fit does, and what `drape run` does to
/// an unfitted mesh before any heavy work.
pub fn check_units(mesh: &ForeignMesh, given: Option<Units>) -> Result<Units, FitError> {
    units::units(&mesh.vertices, given).map_err(|source| FitError::Units {
        path: mesh.path.clone(),
        source,
    })
}

/// The gap of `points` to the body surface.
fn gap(points: &[Vec3], body: &BodySurface) -> GapStats {
    let (mut sum, mut max, mut n, mut inside, mut far) = (0f64, 0f32, 0usize, 0usize, 0usize);
    for &p in points {
        match body.closest(p) {
            Some(h) => {
                sum += h.distance as f64;
                max = max.max(h.distance);
                n += 1;
                inside += usize::from(h.distance < 0.0);
            }
            None => far += 1,
        }
    }
    let pct = |k: usize| 100.0 * k as f32 / points.len().max(1) as f32;
    GapStats {
        mean_mm: (sum / n.max(1) as f64) as f32 * 1e3,
        max_mm: max * 1e3,
        inside_percent: pct(inside),
        far_percent: pct(far),
    }
}

/// Fit `mesh` (read and repaired, file units and axes) onto `model`'s default shape as garment `name`.
pub fn fit(
    model: &BodyModel,
    mesh: &ForeignMesh,
    name: &str,
    opts: &FitOptions,
    progress: &mut dyn FnMut(FitProgress),
) -> Result<FitOutput, FitError> {
    let t0 = Instant::now();
    let path = mesh.path.clone();
    let units = check_units(mesh, opts.units)?;
    if opts.allow_scale && opts.avatar_height.is_some() {
        return Err(FitError::AvatarAndScale);
    }
    let given_scale = opts
        .avatar_height
        .map(|h| avatar_scale(model, h))
        .transpose()?
        .unwrap_or(1.0);
    // The given size is applied with the units, about the file's origin: placement centres it anyway.
    let verts_m: Vec<Vec3> = mesh
        .vertices
        .iter()
        .map(|p| *p * (units.metres() * given_scale))
        .collect();
    let l = Landmarks::new(model, &model.joints(&[]))?;
    progress(FitProgress::Phase("placing on the body"));
    // The arms raised 0, ½ and all the way to horizontal (only the pose asked for, when one is).
    let raises: &[f32] = match opts.pose {
        PoseChoice::Auto => &[0.0, 0.5, 1.0],
        PoseChoice::A => &[0.0],
        PoseChoice::T => &[1.0],
    };
    let candidates: Vec<Vec<Vec3>> = raises
        .iter()
        .map(|&t| model.pose(&[], &raised(&l, t).body_pose(model)).vertices)
        .collect();
    let surfaces: Vec<BodySurface> = candidates
        .iter()
        .map(|v| BodySurface::new(v, &model.faces, 0.08))
        .collect();
    let (placement, on) = place::place(
        &verts_m,
        &surfaces,
        &l,
        &PlaceOptions {
            up: opts.up,
            allow_scale: false,
        },
    )
    .map_err(|source| FitError::Place {
        path: path.clone(),
        source,
    })?;
    // The pose from the sleeves as placed, then the placement again on the body in that pose.
    let arms = match opts.pose {
        PoseChoice::Auto => arm_pose(
            &l,
            opts.pose,
            sleeve_openings(&placement.apply_all(&verts_m), &mesh.faces, &l),
        ),
        _ => raised(&l, raises[on]),
    };
    let pose = arms.body_pose(model);
    let posed = model.pose(&[], &pose);
    let posed_surface = BodySurface::new(&posed.vertices, &model.faces, 0.08);
    let mut placement = place::refine(&placement, &verts_m, &posed_surface, 8);
    if opts.allow_scale {
        placement = place::fit_scale(&placement, &verts_m, &posed_surface);
    }
    let placed = placement.apply_all(&verts_m);
    let wide = BodySurface::new(&posed.vertices, &model.faces, 0.15);
    let gap_before = gap(&placed, &wide);
    let t_place = t0.elapsed().as_secs_f32();
    progress(FitProgress::Phase("fitting on the posed body"));
    let crotch = drape_body::garment::crotch_height(model);
    let (fitted, sim_steps) =
        settle(model, &posed.vertices, &placed, &mesh.faces, crotch, opts, progress).map_err(|source| {
            FitError::Sim {
                path: path.clone(),
                source,
            }
        })?;
    let gap_after = gap(&fitted, &wide);
    let t_sim = t0.elapsed().as_secs_f32();
    progress(FitProgress::Phase("unposing"));
    let binding = garment_binding(model, &posed.vertices, &fitted, &mesh.faces);
    let frame = GarmentFrame::new(model, &binding, &[], &pose);
    let mut unposed = frame.unpose(&fitted);
    let rest_near = BodySurface::new(&model.template, &model.faces, 0.05);
    let pushed_out = push_outside(&mut unposed, &rest_near, CLEARANCE);
    let t_unpose = t0.elapsed().as_secs_f32();
    progress(FitProgress::Phase("registering on the body topology"));
    let skirt_like = drape_body::garment::is_skirt_like(&unposed, &mesh.faces, crotch, l.ankle[0].y.max(l.ankle[1].y));
    let topology = if skirt_like {
        drape_body::garment::skirt::skirt_topology(model)?
    } else {
        Topology::body(model)
    };
    let mut registration = register::register(
        name,
        &unposed,
        &mesh.faces,
        &topology,
        &register::RegisterOptions::default(),
    )
    .map_err(|source| FitError::Register {
        path: path.clone(),
        source,
    })?;
    // A registered vertex is a point of a user triangle, which may cut a concavity of the body.
    push_outside(&mut registration.garment.rest, &rest_near, CLEARANCE);
    let t_total = t0.elapsed().as_secs_f32();
    let report = FitReport {
        file: path.display().to_string(),
        vertices: mesh.vertices.len(),
        faces: mesh.faces.len(),
        repair: mesh.repair.clone(),
        units: units.name(),
        units_given: opts.units.is_some(),
        up: placement.up.name(),
        up_given: opts.up.is_some(),
        front_in_file: placement.front_name(),
        facing_margin_mm: (placement.runner_up - placement.score) * 1e3,
        scale: placement.scale * given_scale,
        scale_allowed: opts.allow_scale,
        avatar_height_m: opts.avatar_height,
        pose: arms.name(),
        pose_choice: opts.pose,
        sleeve_deg: arms.sleeve_deg,
        arm_deg: arms.arm_deg,
        gap_before,
        gap_after,
        sim_steps,
        pushed_out,
        topology: if skirt_like {
            TopologyKind::Skirt.name()
        } else {
            TopologyKind::Body.name()
        },
        registration_mean_mm: registration.error_mean * 1e3,
        registration_max_mm: registration.error_max * 1e3,
        registration_covered_percent: registration.covered * 100.0,
        seconds: FitSeconds {
            place: t_place,
            simulate: t_sim - t_place,
            unpose: t_unpose - t_sim,
            register: t_total - t_unpose,
            total: t_total,
        },
    };
    Ok(FitOutput {
        registration,
        topology,
        unposed,
        faces: mesh.faces.clone(),
        uv: mesh.uv.clone(),
        report,
        placement,
        arms,
        pose,
        placed,
        fitted,
        posed_body: posed.vertices,
    })
}

/// The least gap the fitted garment keeps from the rest body, metres.
pub const CLEARANCE: f32 = 0.003;

/// Move every point of `points` closer to the body than `clearance` (or inside it) out to `clearance`
/// along the body normal; returns how many moved.
fn push_outside(points: &mut [Vec3], body: &BodySurface, clearance: f32) -> usize {
    let mut moved = 0;
    for p in points.iter_mut() {
        if let Some(h) = body.closest(*p)
            && h.distance < clearance * 0.5
        {
            *p = h.point + h.normal * clearance;
            moved += 1;
        }
    }
    moved
}

/// Step 4 of the module doc: the cloth settled on the posed body. Returns the positions and the steps
/// taken.
fn settle(
    model: &BodyModel,
    body: &[Vec3],
    placed: &[Vec3],
    faces: &[[u32; 3]],
    crotch_y: f32,
    opts: &FitOptions,
    progress: &mut dyn FnMut(FitProgress),
) -> Result<(Vec<Vec3>, usize), SimError> {
    let config = SimConfig {
        gravity: [0.0; 3],
        ..SimConfig::default()
    };
    let thickness = config.thickness;
    // Cotton, damped hard: the fit wants a resting state, not the swing into it.
    let fabric = Fabric {
        damping: 6.0,
        ..Fabric::cotton()
    };
    let mesh = ClothMesh::new(placed.to_vec(), faces.to_vec())?;
    let mut sim = Simulator::new(&mesh, &fabric, config)?;
    sim.set_threads(opts.threads)?;
    let collider = Collider::new(model.faces.clone(), model.num_vertices());
    let frame = collider.frame(body.to_vec())?;
    let depth = 0.15;
    let near = near_triangles(placed, &collider, &frame, depth);
    let surface = Surface::new(&frame, &near, depth);
    // Cloth that starts inside: out to the thickness, before the first step (the substeps' queries
    // reach 16 mm only).
    let mut gaps: Vec<f32> = placed
        .iter()
        .filter_map(|&p| surface.signed(p).map(|c| c.distance))
        .collect();
    let target = if gaps.is_empty() {
        thickness
    } else {
        let mid = gaps.len() / 2;
        (*gaps.select_nth_unstable_by(mid, f32::total_cmp).1).max(thickness)
    };
    let mut start = placed.to_vec();
    for p in &mut start {
        if let Some(c) = surface.signed(*p)
            && c.distance < thickness
        {
            *p = c.point + c.normal * thickness;
        }
    }
    sim.set_state(&start, None)?;
    let dt = 1.0 / 30.0;
    let mut steps = 0;
    for k in 0..opts.steps {
        let accel: Vec<Vec3> = sim
            .positions()
            .iter()
            .map(|&p| match surface.signed(p) {
                // None at the median gap, all of it `pull_ramp` further out; none below the crotch
                // where a skirt hangs free (its gap there is its cut, not slack: pulled, a dress
                // folded in between the legs, 20 mm from the original).
                Some(c) if c.distance > target && c.point.y > crotch_y => {
                    let t = ((c.distance - target) / opts.pull_ramp.max(1e-4)).min(1.0);
                    -c.normal * opts.pull * t
                }
                _ => Vec3::ZERO,
            })
            .collect();
        sim.set_accelerations(&accel)?;
        sim.step(dt, Some((&collider, &frame, &frame)))?;
        // What went in deeper than the substeps look: back out (the sequence's end-of-step repair).
        let mut pushes = Vec::new();
        for (i, &p) in sim.positions().iter().enumerate() {
            if let Some(c) = surface.signed(p)
                && c.distance < 0.0
            {
                pushes.push((i, c.point + c.normal * thickness, c.normal));
            }
        }
        for (i, to, n) in pushes {
            sim.push_out(i, to, n);
        }
        steps = k + 1;
        progress(FitProgress::Step {
            done: steps,
            total: opts.steps,
        });
        // At rest: the fastest vertex under 5 mm/s.
        let fastest = sim.velocities().iter().map(|v| v.length()).fold(0.0f32, f32::max);
        if k >= 8 && fastest < 0.005 {
            break;
        }
    }
    Ok((sim.positions().to_vec(), steps))
}

/// Step 5's skinning weights of the garment `points` [N] on the posed `body`: the closest body point's
/// triangle corners blended, smoothed over the garment's edges, the top `K` kept.
fn garment_binding(model: &BodyModel, body: &[Vec3], points: &[Vec3], faces: &[[u32; 3]]) -> SkinBinding {
    let (k, nj) = (model.skin.per_vertex, model.num_joints());
    let surface = BodySurface::new(body, &model.faces, 0.15);
    let dense: Vec<Vec<f32>> = points
        .iter()
        .map(|&p| {
            let mut w = vec![0f32; nj];
            let corners: Vec<(usize, f32)> = match surface.closest(p) {
                Some(h) => model.faces[h.face as usize]
                    .iter()
                    .zip(h.bary)
                    .map(|(&v, b)| (v as usize, b))
                    .collect(),
                // Far from the body (a long hem): the nearest body vertex.
                None => {
                    let v = body
                        .iter()
                        .enumerate()
                        .min_by(|a, b| a.1.distance_squared(p).total_cmp(&b.1.distance_squared(p)))
                        .map_or(0, |x| x.0);
                    vec![(v, 1.0)]
                }
            };
            for (v, b) in corners {
                for s in v * k..(v + 1) * k {
                    w[model.skin.joints[s] as usize] += model.skin.weights[s] * b;
                }
            }
            w
        })
        .collect();
    let dense = smooth_weights(dense, faces, WEIGHT_SMOOTHING);
    let mut joints = Vec::with_capacity(points.len() * k);
    let mut weights = Vec::with_capacity(points.len() * k);
    for w in &dense {
        let mut idx: Vec<usize> = (0..nj).collect();
        idx.sort_by(|&a, &b| w[b].total_cmp(&w[a]));
        let kept: f32 = idx[..k.min(nj)].iter().map(|&j| w[j]).sum::<f32>().max(1e-12);
        for slot in 0..k {
            match idx.get(slot) {
                Some(&j) if w[j] > 0.0 => {
                    joints.push(j as u16);
                    weights.push(w[j] / kept);
                }
                _ => {
                    joints.push(0);
                    weights.push(0.0);
                }
            }
        }
    }
    SkinBinding {
        per_vertex: k,
        joints,
        weights,
        num_betas: 0,
        shapedirs: vec![],
        posedirs: None,
    }
}

/// Sweeps of neighbour averaging of the garment's skinning weights (a few garment edges' reach).
const WEIGHT_SMOOTHING: usize = 6;

/// `rounds` of smoothing of per-vertex weight rows `dense` [N][joints] over the mesh's edges: each
/// row becomes half its own plus half its neighbours' mean (a vertex without neighbours keeps its
/// row). A convex combination, so rows that sum to 1 still do, and a field equal on every vertex
/// is left as it is.
fn smooth_weights(mut dense: Vec<Vec<f32>>, faces: &[[u32; 3]], rounds: usize) -> Vec<Vec<f32>> {
    let mut neighbours = vec![Vec::new(); dense.len()];
    for (a, b) in drape_body::garment::mesh::unique_edges(faces) {
        neighbours[a as usize].push(b);
        neighbours[b as usize].push(a);
    }
    for _ in 0..rounds {
        dense = (0..dense.len())
            .map(|i| {
                let nb = &neighbours[i];
                if nb.is_empty() {
                    return dense[i].clone();
                }
                let inv = 0.5 / nb.len() as f32;
                (0..dense[i].len())
                    .map(|j| 0.5 * dense[i][j] + inv * nb.iter().map(|&n| dense[n as usize][j]).sum::<f32>())
                    .collect()
            })
            .collect();
    }
    dense
}

/// The garment's colour in previews.
pub const GARMENT_COLOUR: [f32; 3] = [0.85, 0.45, 0.35];

impl FitOutput {
    /// A preview: columns "as placed" (posed body), "after the fit" (posed body), "registered" (rest
    /// body); rows front and side.
    pub fn preview(&self, model: &BodyModel) -> ContactSheet {
        let g = &self.registration.garment;
        let mesh = |vertices, faces, colour| PreviewMesh {
            vertices,
            faces,
            colour,
        };
        let root = Vec3::ZERO;
        let frames = vec![
            (
                root,
                vec![
                    mesh(&self.posed_body[..], &model.faces[..], drape_body::preview::BODY_COLOUR),
                    mesh(&self.placed[..], &self.faces[..], GARMENT_COLOUR),
                ],
            ),
            (
                root,
                vec![
                    mesh(&self.posed_body[..], &model.faces[..], drape_body::preview::BODY_COLOUR),
                    mesh(&self.fitted[..], &self.faces[..], GARMENT_COLOUR),
                ],
            ),
            (
                root,
                vec![
                    mesh(&model.template[..], &model.faces[..], drape_body::preview::BODY_COLOUR),
                    mesh(&g.rest[..], &g.faces[..], GARMENT_COLOUR),
                ],
            ),
        ];
        contact_sheet_meshes(&frames, Quat::IDENTITY)
    }
}

#[cfg(test)]
mod tests {
    use super::smooth_weights;

    /// On a strip of two triangles (vertices 0-1-2-3, edges 01 02 12 13 23): the analytic first
    /// round for a spike at vertex 0, rows that stay convex, and a uniform field left as it is.
    #[test]
    fn smoothing_averages_over_the_edges_and_keeps_a_uniform_field() {
        let faces = [[0, 1, 2], [1, 3, 2]];
        let spike = vec![vec![1.0, 0.0], vec![0.0, 1.0], vec![0.0, 1.0], vec![0.0, 1.0]];
        let one = smooth_weights(spike.clone(), &faces, 1);
        // Vertex 0 (neighbours 1, 2): 0.5 · 1 + 0.5 · 0 in the first joint; vertex 1 (0, 2, 3):
        // 0.5 · 0 + 0.5 · 1/3; vertex 3 (1, 2) sees no spike.
        let want = [[0.5, 0.5], [1.0 / 6.0, 5.0 / 6.0], [1.0 / 6.0, 5.0 / 6.0], [0.0, 1.0]];
        for (got, want) in one.iter().zip(want) {
            for (g, w) in got.iter().zip(want) {
                assert!((g - w).abs() < 1e-6, "{one:?}");
            }
        }
        for row in smooth_weights(spike, &faces, 6) {
            assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-5, "{row:?}");
            assert!(row.iter().all(|w| (0.0..=1.0).contains(w)), "{row:?}");
        }
        let uniform = vec![vec![0.25, 0.75]; 4];
        assert_eq!(smooth_weights(uniform.clone(), &faces, 6), uniform);
        // A vertex on no face keeps its row.
        let lone = smooth_weights(vec![vec![1.0, 0.0], vec![0.0, 1.0]], &[], 3);
        assert_eq!(lone, vec![vec![1.0, 0.0], vec![0.0, 1.0]]);
    }
}
