//! The XPBD cloth solver: small steps, one constraint pass per substep, collisions last.

use std::sync::{Arc, OnceLock};
use std::time::Instant;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::cloth::{ClothError, ClothMesh, Hinge, Link, dihedral};
use crate::collider::{Collider, ColliderFrame, FrameSizeError, Sweep};
use crate::fabric::Fabric;
use crate::partition::{PartPositions, Parts, pass, split, vertex_parts};
use crate::tether::{self, Tether};

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Cloth(#[from] ClothError),
    #[error("cloth vertex {vertex} became {value:?} in substep {substep}: the simulation diverged")]
    Diverged {
        vertex: usize,
        substep: u32,
        value: [f32; 3],
    },
    #[error(transparent)]
    ColliderSize(#[from] FrameSizeError),
    #[error("{what} has {got} entries for a cloth of {want} vertices")]
    Size {
        what: &'static str,
        got: usize,
        want: usize,
    },
    #[error("invalid time step {dt} s")]
    TimeStep { dt: f32 },
    #[error("vertex {vertex} is not pinned, so it cannot be moved kinematically")]
    NotPinned { vertex: usize },
    #[error("cannot start the solver's threads: {0}")]
    Threads(String),
}

/// Solver settings, independent of the fabric.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SimConfig {
    /// Fewest substeps per step: stiffness and damping behaviour is tuned for at least this many.
    pub min_substeps: u32,
    /// Most substeps per step, the cost cap for very fast motion.
    pub max_substeps: u32,
    /// The most the body may move near the cloth in one substep, metres. Keeping it below the
    /// collision thickness is what prevents tunnelling on kicks and spins.
    pub max_body_motion: f32,
    /// Cloth thickness: vertices are kept at least this far outside the body, metres.
    pub thickness: f32,
    /// Gravity, m/s² (Y up).
    pub gravity: [f32; 3],
    /// Stretch passes per substep.
    pub iterations: u32,
    /// Bending passes per substep, interleaved with the first stretch passes. Bending is the costly
    /// constraint (a dihedral angle and four gradients) and the soft one: stretch, the stiff one, is what
    /// needs the extra passes to converge.
    pub bending_iterations: u32,
    /// Parts the constraints are split into so that threads can project them at once
    /// (`crate::partition`). Results depend on this number, not on the thread count.
    #[serde(default = "default_partitions")]
    pub partitions: u32,
    /// Long-range attachments for cloth that hangs from pinned vertices (`crate::tether`): each free
    /// vertex stays within its geodesic rest distance × (1 + this) of the nearest pinned vertex. `None`
    /// turns them off; cloth without pins has none either way.
    #[serde(default = "default_tether_allowance")]
    pub tether_allowance: Option<f32>,
}

fn default_partitions() -> u32 {
    2
}

fn default_tether_allowance() -> Option<f32> {
    Some(0.01)
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            min_substeps: 10,
            max_substeps: 96,
            max_body_motion: 0.004,
            thickness: 0.004,
            gravity: [0.0, -9.81, 0.0],
            iterations: 4,
            bending_iterations: 2,
            partitions: default_partitions(),
            tether_allowance: default_tether_allowance(),
        }
    }
}

/// What one step did.
#[derive(Clone, Copy, Debug, Default)]
pub struct StepStats {
    pub substeps: u32,
    /// Vertex-substeps in contact with the collider.
    pub contacts: u64,
    /// Collision queries made (vertex-substeps not culled).
    pub queries: u64,
    /// Wall-clock seconds per phase: [body hash and substep count, integration, bending, stretch,
    /// collision]. For profiling (the bench prints them).
    pub seconds: [f32; 5],
}

/// The state of one garment being simulated.
pub struct Simulator {
    config: SimConfig,
    fabric: Fabric,
    /// [V] positions and velocities, metres and m/s.
    x: Vec<Vec3>,
    v: Vec<Vec3>,
    /// [V] predicted positions within a substep.
    p: Vec<Vec3>,
    /// [V] inverse masses, 1/kg; 0 pins a vertex.
    w: Vec<f32>,
    /// [V] external accelerations added to gravity, m/s² (zero unless set: the fit's pull toward the
    /// body, `crate::fit`).
    accel: Vec<Vec3>,
    /// The constraints, split into parts that threads project at once.
    stretch: Parts<Link>,
    hinges: Parts<Hinge>,
    /// XPBD Lagrange multipliers, per constraint (aligned with `stretch.items`, `hinges.items`), reset
    /// at each substep and accumulated over its iterations (without them, each extra iteration would
    /// stiffen a compliant constraint).
    lambda_stretch: Vec<f32>,
    lambda_hinge: Vec<f32>,
    /// Long-range attachments to the pinned vertices; `None` until the first step after a pin changes.
    tethers: Option<Vec<Tether>>,
    /// Pinned vertices to carry during the next step: (vertex, where it starts, where it ends), metres.
    /// A pinned vertex moves linearly between the two over the step's substeps (a kinematic waistband
    /// following the body), so the cloth around it sees a smooth motion, not a jump per frame.
    pin_paths: Vec<(u32, Vec3, Vec3)>,
    /// [V] what the collision pass remembers of each vertex between substeps.
    memory: Vec<ContactMemory>,
    friction_scale: f32,
    /// Threads for the constraint and collision passes; `None` runs them on the caller's thread.
    pool: Option<Arc<rayon::ThreadPool>>,
}

impl Simulator {
    /// Start at the mesh's rest shape, at rest.
    pub fn new(mesh: &ClothMesh, fabric: &Fabric, config: SimConfig) -> Result<Self, SimError> {
        let mesh = ClothMesh::new(mesh.rest.clone(), mesh.triangles.clone())?;
        let w = mesh
            .vertex_masses(fabric.density)
            .iter()
            .map(|&m| if m > 0.0 { 1.0 / m } else { 0.0 })
            .collect();
        let n = mesh.rest.len();
        let parts = config.partitions.max(1) as usize;
        let vertex_part = vertex_parts(&mesh.rest, parts);
        let stretch = split(&mesh.stretch_links(), &vertex_part, parts, |l| [l.a, l.b]);
        let hinges = split(&mesh.hinges(), &vertex_part, parts, |h| h.v);
        Ok(Self {
            config,
            fabric: fabric.clone(),
            x: mesh.rest.clone(),
            v: vec![Vec3::ZERO; n],
            p: mesh.rest.clone(),
            w,
            accel: vec![Vec3::ZERO; n],
            lambda_stretch: vec![0.0; stretch.items.len()],
            lambda_hinge: vec![0.0; hinges.items.len()],
            stretch,
            hinges,
            tethers: None,
            pin_paths: Vec::new(),
            memory: mesh.rest.iter().map(|&p| ContactMemory::unknown(p)).collect(),
            friction_scale: 1.0,
            pool: None,
        })
    }

    /// The solver's thread pool, if it has more than one thread (for per-frame work beside the step).
    pub fn pool(&self) -> Option<&rayon::ThreadPool> {
        self.pool.as_deref()
    }

    /// Step on `threads` threads (1: the caller's thread only). Results do not depend on it. A data set
    /// run that simulates one sequence per core keeps 1.
    pub fn set_threads(&mut self, threads: usize) -> Result<(), SimError> {
        self.pool = if threads > 1 {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(|i| format!("drape-sim-{i}"))
                .build()
                .map_err(|e| SimError::Threads(e.to_string()))?;
            Some(Arc::new(pool))
        } else {
            None
        };
        Ok(())
    }

    /// [V] current positions, metres.
    pub fn positions(&self) -> &[Vec3] {
        &self.x
    }

    /// [V] current velocities, m/s.
    pub fn velocities(&self) -> &[Vec3] {
        &self.v
    }

    /// The stretch links (edges at rest length), for strain metrics.
    pub fn stretch_links(&self) -> &[Link] {
        &self.stretch.items
    }

    /// Lumped masses, kg (∞ for pinned vertices).
    pub fn masses(&self) -> Vec<f32> {
        self.w
            .iter()
            .map(|&w| if w > 0.0 { 1.0 / w } else { f32::INFINITY })
            .collect()
    }

    /// Move the cloth to `x` (metres) and set its velocities to `v` (m/s): kinematic placement, e.g. the
    /// garment template carried by the body while the sequence blends in.
    pub fn set_state(&mut self, x: &[Vec3], v: Option<&[Vec3]>) -> Result<(), SimError> {
        let want = self.x.len();
        if x.len() != want {
            return Err(SimError::Size {
                what: "positions",
                got: x.len(),
                want,
            });
        }
        self.x.copy_from_slice(x);
        for (m, &p) in self.memory.iter_mut().zip(x) {
            *m = ContactMemory::unknown(p);
        }
        match v {
            Some(v) if v.len() != want => {
                return Err(SimError::Size {
                    what: "velocities",
                    got: v.len(),
                    want,
                });
            }
            Some(v) => self.v.copy_from_slice(v),
            None => self.v.iter_mut().for_each(|v| *v = Vec3::ZERO),
        }
        Ok(())
    }

    /// Scale the fabric's friction against the collider (1 = the preset's). A settle without friction
    /// lets the cloth slide out of the strain the blend-in pressed into it; static friction would hold it.
    pub fn set_friction_scale(&mut self, scale: f32) {
        self.friction_scale = scale.max(0.0);
    }

    /// Move free vertex `i` to `to` (metres) between steps, out of the collider along its outward
    /// `normal` there, and drop the velocity that points back in. For cloth found inside the body deeper
    /// than the substeps' collision queries reach ([`crate::GarmentSim`] looks after every step). Returns
    /// false (and does nothing) for a pinned vertex: it is carried, not simulated.
    pub fn push_out(&mut self, i: usize, to: Vec3, normal: Vec3) -> bool {
        if self.w[i] == 0.0 {
            return false;
        }
        self.x[i] = to;
        let inward = self.v[i].dot(normal).min(0.0);
        self.v[i] -= normal * inward;
        self.memory[i] = ContactMemory::unknown(to);
        true
    }

    /// Per-vertex accelerations (m/s², [V]) added to gravity from the next step on, until set again.
    pub fn set_accelerations(&mut self, a: &[Vec3]) -> Result<(), SimError> {
        if a.len() != self.accel.len() {
            return Err(SimError::Size {
                what: "accelerations",
                got: a.len(),
                want: self.accel.len(),
            });
        }
        self.accel.copy_from_slice(a);
        Ok(())
    }

    /// Pin vertex `i` where it is (infinite mass).
    pub fn pin(&mut self, i: usize) {
        self.w[i] = 0.0;
        self.tethers = None;
    }

    /// The long-range attachments in effect (built from the pins at the next step if they changed).
    fn tethers(&mut self) -> &[Tether] {
        let (w, links, allowance) = (&self.w, &self.stretch.items, self.config.tether_allowance);
        self.tethers.get_or_insert_with(|| {
            let pinned: Vec<u32> = (0..w.len() as u32).filter(|&i| w[i as usize] == 0.0).collect();
            match allowance {
                Some(allowance) if !pinned.is_empty() => tether::tethers(w.len(), links, &pinned, allowance),
                _ => Vec::new(),
            }
        })
    }

    /// Where pinned vertices go during the next [`Simulator::step`]: each `(vertex, target)` moves
    /// linearly from its current position to `target` (metres) over the step. Vertices that are not
    /// pinned are refused; the targets are used by one step only.
    pub fn move_pinned(&mut self, targets: &[(u32, Vec3)]) -> Result<(), SimError> {
        self.pin_paths.clear();
        for &(i, to) in targets {
            let Some(&w) = self.w.get(i as usize) else {
                return Err(SimError::Size {
                    what: "pinned vertex index",
                    got: i as usize,
                    want: self.w.len(),
                });
            };
            if w != 0.0 {
                return Err(SimError::NotPinned { vertex: i as usize });
            }
            self.pin_paths.push((i, self.x[i as usize], to));
        }
        Ok(())
    }

    /// Advance by `dt` seconds while the collider moves linearly from `collider.1` to `collider.2`.
    pub fn step(
        &mut self,
        dt: f32,
        collider: Option<(&Collider, &ColliderFrame, &ColliderFrame)>,
    ) -> Result<StepStats, SimError> {
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(SimError::TimeStep { dt });
        }
        // Far enough to see any surface a vertex can reach within one substep, and no further.
        let query_radius = 2.0 * self.config.thickness + 2.0 * self.config.max_body_motion;
        let mut region = (Vec3::ZERO, Vec3::ZERO);
        let sweep = match collider {
            Some((c, from, to)) => {
                for f in [from, to] {
                    if f.points.len() != c.vertices {
                        return Err(FrameSizeError {
                            got: f.points.len(),
                            want: c.vertices,
                        }
                        .into());
                    }
                }
                // The cloth's reach this step: where it is, where its velocity takes it, plus a margin
                // for what contacts and constraints add. A vertex that still leaves the box falls back
                // to a sweep of the whole body (below), so the box only decides speed, not results.
                let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
                for (x, v) in self.x.iter().zip(&self.v) {
                    let y = *x + *v * dt;
                    lo = lo.min(x.min(y));
                    hi = hi.max(x.max(y));
                }
                let pad = Vec3::splat(query_radius + REGION_MARGIN);
                region = (
                    lo - pad + Vec3::splat(query_radius),
                    hi + pad - Vec3::splat(query_radius),
                );
                Some(c.sweep_within(from, to, query_radius, lo - pad, hi + pad))
            }
            None => None,
        };
        let full_sweep = OnceLock::new();
        let mut clock = Instant::now();
        let mut seconds = [0.0f32; 5];
        let mut lap = |k: usize| {
            let now = Instant::now();
            seconds[k] += (now - clock).as_secs_f32();
            clock = now;
        };
        // Substeps: enough that the body near the cloth moves at most `max_body_motion` in each.
        let motion = sweep.as_ref().map_or(0.0, |s| s.max_motion_near(&self.x));
        // The culling bound must hold for every body vertex, not just those found near the cloth.
        let body_motion_all = sweep.as_ref().map_or(0.0, |s| s.max_motion());
        let substeps = ((motion / self.config.max_body_motion).ceil() as u32).clamp(
            self.config.min_substeps,
            self.config.max_substeps.max(self.config.min_substeps),
        );
        let h = dt / substeps as f32;
        let gravity = Vec3::from_array(self.config.gravity);
        let up = (-gravity).normalize_or_zero();
        let keep = (-self.fabric.damping * h).exp();
        let mut stats = StepStats {
            substeps,
            ..StepStats::default()
        };
        // Taken out for the step (the passes borrow `self.p`), put back at its end; a step that fails
        // leaves `None`, so the next one rebuilds them.
        self.tethers();
        let tethers = self.tethers.take().unwrap_or_default();
        lap(0);
        for sub in 0..substeps {
            for i in 0..self.x.len() {
                if self.w[i] > 0.0 {
                    self.v[i] = (self.v[i] + (gravity + self.accel[i]) * h) * keep;
                    self.p[i] = self.x[i] + self.v[i] * h;
                } else {
                    self.p[i] = self.x[i];
                }
            }
            let s1 = (sub + 1) as f32 / substeps as f32;
            for &(i, from, to) in &self.pin_paths {
                self.p[i as usize] = from.lerp(to, s1);
            }
            let alpha_s = 1.0 / (self.fabric.stretch_stiffness.max(1e-9) * h * h);
            let alpha_b = 1.0 / (self.fabric.bending_rigidity.max(1e-12) * h * h);
            self.lambda_stretch.iter_mut().for_each(|l| *l = 0.0);
            self.lambda_hinge.iter_mut().for_each(|l| *l = 0.0);
            lap(1);
            for it in 0..self.config.iterations.max(self.config.bending_iterations).max(1) {
                // Symmetric Gauss–Seidel: alternate the sweep direction, so no constraint order is
                // favoured (a one-way sweep sustains a sub-millimetre flutter in light fabric). Pass
                // counts are even for that reason.
                let reverse = it % 2 == 1;
                let pool = self.pool.as_deref();
                if it < self.config.bending_iterations {
                    let (w, hinges) = (&self.w, &self.hinges);
                    pass(
                        &mut self.p,
                        hinges,
                        &mut self.lambda_hinge,
                        pool,
                        reverse,
                        |p, items, lambda| project_hinges(p, w, items, lambda, alpha_b, reverse),
                    );
                    lap(2);
                }
                if it >= self.config.iterations {
                    continue;
                }
                let (w, stretch) = (&self.w, &self.stretch);
                pass(
                    &mut self.p,
                    stretch,
                    &mut self.lambda_stretch,
                    pool,
                    reverse,
                    |p, items, lambda| project_links(p, w, items, lambda, alpha_s, reverse),
                );
                lap(3);
            }
            // After the local passes, before contact: a tether may pull a vertex towards the body, and
            // contact (last) keeps the final word on where a vertex may be.
            let memory = &self.memory;
            tether::project(&mut self.p, &tethers, |v| memory[v].touching, up, self.config.thickness);
            if let Some(sweep) = &sweep {
                let contact = Contacts {
                    sweep,
                    full: &full_sweep,
                    collider,
                    region,
                    query_radius,
                    thickness: self.config.thickness,
                    mu: self.fabric.friction * self.friction_scale,
                    s0: sub as f32 / substeps as f32,
                    s1: (sub + 1) as f32 / substeps as f32,
                    // The body's surface moves at most this far in one substep (vertices move linearly,
                    // so every surface point moves at most as far as its fastest corner).
                    body_sub: body_motion_all / substeps as f32,
                };
                let (queries, contacts) =
                    contact.resolve(&mut self.p, &mut self.memory, &self.x, &self.w, self.pool.as_deref());
                stats.queries += queries;
                stats.contacts += contacts;
            }
            lap(4);
            for i in 0..self.x.len() {
                let p = self.p[i];
                if !p.is_finite() {
                    return Err(SimError::Diverged {
                        vertex: i,
                        substep: sub,
                        value: p.to_array(),
                    });
                }
                self.v[i] = (p - self.x[i]) / h;
                self.x[i] = p;
            }
        }
        lap(1);
        self.tethers = Some(tethers);
        stats.seconds = seconds;
        self.pin_paths.clear();
        Ok(stats)
    }
}

/// How far beyond its predicted box (metres) the cloth may go within one step before collision queries
/// fall back to a sweep of the whole collider.
const REGION_MARGIN: f32 = 0.1;

/// One cloth vertex as the collision pass left it.
#[derive(Clone, Copy, Debug)]
struct ContactMemory {
    /// Culling: while the vertex stays within `slack` metres of `anchor` it is known to be farther than
    /// the thickness from the body, so its closest-point query can be skipped. Set at each query from
    /// the distance found; reduced every substep by the most any body vertex can have moved.
    slack: f32,
    anchor: Vec3,
    /// In contact with the collider at the end of the last substep. Such a vertex is held by the body,
    /// and the straight line to its tether's anchor may run through the body, so its tether rests.
    touching: bool,
    /// The body triangle closest at the last query (`u32::MAX`: none), tried first at the next.
    last: u32,
}

impl ContactMemory {
    /// Nothing known yet: query at the next substep.
    fn unknown(at: Vec3) -> Self {
        Self {
            slack: 0.0,
            anchor: at,
            touching: false,
            last: u32::MAX,
        }
    }
}

/// Collision response for one substep: every cloth vertex against the body's sweep.
struct Contacts<'a, 's> {
    sweep: &'s Sweep<'a>,
    /// A sweep of the whole collider, made the first time a vertex leaves `region`.
    full: &'s OnceLock<Sweep<'a>>,
    collider: Option<(&'a Collider, &'a ColliderFrame, &'a ColliderFrame)>,
    /// The box `sweep` covers, metres.
    region: (Vec3, Vec3),
    query_radius: f32,
    thickness: f32,
    /// Friction coefficient in effect.
    mu: f32,
    /// The substep's start and end as fractions of the step.
    s0: f32,
    s1: f32,
    /// The most the body surface moves in one substep, metres.
    body_sub: f32,
}

/// Vertices per task of the parallel collision pass: enough work (~1 µs a query) to hide the hand-off.
const COLLISION_CHUNK: usize = 512;

impl Contacts<'_, '_> {
    /// Push every vertex of `p` out of the body and apply friction; returns (queries, contacts). Each
    /// vertex only reads and writes its own entries, so the chunks run on `pool` in any order with the
    /// same result.
    fn resolve(
        &self,
        p: &mut [Vec3],
        memory: &mut [ContactMemory],
        x: &[Vec3],
        w: &[f32],
        pool: Option<&rayon::ThreadPool>,
    ) -> (u64, u64) {
        let chunk = |start: usize, p: &mut [Vec3], memory: &mut [ContactMemory]| {
            let mut counts = (0u64, 0u64);
            for j in 0..p.len() {
                let i = start + j;
                if w[i] == 0.0 {
                    continue;
                }
                let (q, c) = self.vertex(&mut p[j], &mut memory[j], x[i]);
                memory[j].touching = c;
                counts.0 += q as u64;
                counts.1 += c as u64;
            }
            counts
        };
        match pool {
            Some(pool) if p.len() > COLLISION_CHUNK => {
                use rayon::prelude::*;
                pool.install(|| {
                    p.par_chunks_mut(COLLISION_CHUNK)
                        .zip(memory.par_chunks_mut(COLLISION_CHUNK))
                        .enumerate()
                        .map(|(k, (p, m))| chunk(k * COLLISION_CHUNK, p, m))
                        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
                })
            }
            _ => chunk(0, p, memory),
        }
    }

    /// One vertex at predicted position `p` (was at `x` before the substep): (queried, in contact).
    fn vertex(&self, p: &mut Vec3, memory: &mut ContactMemory, x: Vec3) -> (bool, bool) {
        let ContactMemory {
            slack, anchor, last, ..
        } = memory;
        *slack -= self.body_sub;
        if *slack > 0.0 && p.distance_squared(*anchor) < *slack * *slack {
            // Distance to the body is Lipschitz in both the point and the surface: still clear of it
            // by more than the thickness.
            return (false, false);
        }
        let at = *p;
        let found = if at.cmpge(self.region.0).all() && at.cmple(self.region.1).all() {
            self.sweep.closest_from(at, self.s1, Some(*last))
        } else {
            let (c, from, to) = self.collider.expect("a sweep comes from a collider");
            self.full
                .get_or_init(|| c.sweep(from, to, self.query_radius))
                .closest_from(at, self.s1, Some(*last))
        };
        *anchor = at;
        *last = found.as_ref().map_or(u32::MAX, |c| c.triangle);
        *slack = match &found {
            None => self.query_radius - self.thickness,
            Some(c) if c.distance > 0.0 => at.distance(c.point) - self.thickness,
            Some(_) => 0.0,
        };
        let Some(c) = found else {
            return (true, false);
        };
        let depth = self.thickness - c.distance;
        if depth <= 0.0 {
            return (true, false);
        }
        *slack = 0.0;
        *p += c.normal * depth;
        // Coulomb friction in position form: cancel the tangential slip relative to the body surface,
        // fully while it is small (static), else by μ·depth (kinetic).
        let body_motion = c.point - self.sweep.surface_point(&c, self.s0);
        let slip = (*p - x) - body_motion;
        let tangential = slip - c.normal * slip.dot(c.normal);
        let t_len = tangential.length();
        if t_len > 0.0 {
            let cancel = if t_len < self.mu * depth {
                1.0
            } else {
                (self.mu * depth / t_len).min(1.0)
            };
            *p -= tangential * cancel;
        }
        (true, true)
    }
}

/// Call `f(k)` for k in 0..n, forwards or backwards.
#[inline]
fn sweep_order(n: usize, reverse: bool, mut f: impl FnMut(usize)) {
    if reverse {
        (0..n).rev().for_each(&mut f);
    } else {
        (0..n).for_each(&mut f);
    }
}

/// One Gauss–Seidel pass over distance constraints with compliance `alpha` (already divided by h²).
fn project_links(p: &mut PartPositions, w: &[f32], links: &[Link], lambda: &mut [f32], alpha: f32, reverse: bool) {
    sweep_order(links.len(), reverse, |k| {
        let l = &links[k];
        let (a, b) = (l.a as usize, l.b as usize);
        let wsum = w[a] + w[b];
        if wsum == 0.0 {
            return;
        }
        let d = p.get(a) - p.get(b);
        let len = d.length();
        if len < 1e-9 {
            return;
        }
        let c = len - l.rest;
        let dlambda = (-c - alpha * lambda[k]) / (wsum + alpha);
        lambda[k] += dlambda;
        let corr = d * (dlambda / len);
        p.shift(a, corr * w[a]);
        p.shift(b, -corr * w[b]);
    });
}

/// One Gauss–Seidel pass over the bending hinges: C = θ − θ₀ with compliance `alpha_per_weight` / the
/// hinge's weight (already divided by h²).
fn project_hinges(
    p: &mut PartPositions,
    w: &[f32],
    hinges: &[Hinge],
    lambda: &mut [f32],
    alpha_per_weight: f32,
    reverse: bool,
) {
    sweep_order(hinges.len(), reverse, |k| {
        let h = &hinges[k];
        let idx = h.v.map(|i| i as usize);
        let (angle, grad) = dihedral(idx.map(|i| p.get(i)));
        // Keep the difference in (−π, π]: a hinge that flipped through ±π must not snap the long way.
        let mut c = angle - h.rest;
        if c > std::f32::consts::PI {
            c -= std::f32::consts::TAU;
        } else if c < -std::f32::consts::PI {
            c += std::f32::consts::TAU;
        }
        let alpha = alpha_per_weight / h.weight;
        let denom: f32 = (0..4).map(|j| w[idx[j]] * grad[j].length_squared()).sum::<f32>() + alpha;
        if denom < 1e-12 {
            return;
        }
        let dlambda = (-c - alpha * lambda[k]) / denom;
        lambda[k] += dlambda;
        for j in 0..4 {
            p.shift(idx[j], grad[j] * (w[idx[j]] * dlambda));
        }
    });
}
