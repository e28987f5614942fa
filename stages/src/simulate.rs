//! The simulation graph: ground truth from the reference cloth simulator (drape-sim).
//!
//! ```text
//! pose (motion frames retargeted onto the body) ─▶ simulate (1 worker: the cloth state) ─┬▶ cache (USD | PC2 | GLB)
//!                                                                                       ├▶ body cache (PC2 + --with-body)
//!                                                                                       ├▶ preview (PNG sheet, --preview)
//!                                                                                       └▶ quality
//! ```
//!
//! The simulator is stateful (frame t needs frame t − 1), so it runs one worker; the pose source runs
//! ahead of it by the edge capacity. Cache sinks write under temporary names and rename on finish, so a
//! cancelled or failed run leaves no file under the final name. [`run_dataset`] runs many such graphs,
//! one per (motion, garment, fabric) item, on a pool of threads into a data set folder
//! (`drape_sim::dataset`).

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use drape_body::garment::mesh::CornerUv;
use drape_body::garment::{self, Garment, Topology, file};
use drape_body::retarget::Retargeter;
use drape_body::{BodyModel, BodyPose};
use drape_formats::cache::{
    AnimatedMeshWriter, CacheMeta, MeshDesc, MeshFrame, MeshTopology, UsdEncoding, create_writer,
};
use drape_formats::motion::{Motion, read_motion};
use drape_pipeline::{
    CancelToken, FrameMeta, Graph, PipelineError, Sink, SinkSpec, Spec, StageError, source_fn, transform_fn,
};
use drape_sim::dataset::{self, DatasetIndex, FailedItem, ItemKey, ItemRecord};
use drape_sim::{Fabric, GarmentSim, SequenceConfig, SequenceQuality, SimFrame};

pub use crate::sinks::cache::body_cache_path;
use crate::sinks::cache::{MeshPoints, point_velocities, provenance, uv_set};

#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    #[error(transparent)]
    Garment(#[from] crate::garment::GarmentError),
    #[error("unknown fabric `{0}`: expected cotton, denim, silk or leather")]
    Fabric(String),
    #[error("{}: {message}", path.display())]
    Output { path: PathBuf, message: String },
    #[error(transparent)]
    GarmentFile(#[from] file::GarmentFileError),
    #[error(transparent)]
    Joint(#[from] garment::parts::MissingJoint),
    #[error(transparent)]
    Motion(#[from] drape_formats::motion::MotionError),
    #[error(transparent)]
    Sequence(#[from] drape_sim::SequenceError),
    #[error(transparent)]
    Retarget(#[from] drape_body::retarget::RetargetError),
    #[error(transparent)]
    Cache(#[from] drape_formats::cache::CacheError),
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    #[error(transparent)]
    Dataset(#[from] dataset::DatasetError),
    #[error("{}: {message}", path.display())]
    Io { path: PathBuf, message: String },
}

pub use crate::garment::GarmentSpec;

/// A garment and the topology it lives on.
pub struct LoadedGarment {
    pub garment: Garment,
    pub topology: Topology,
    /// Texture coordinates per face corner (the OBJ's own or the atlas layout).
    pub uv: Option<CornerUv>,
    /// The body mesh's, for caches that carry the body.
    pub body_uv: Option<CornerUv>,
}

/// Make or read the garment of `spec` on `model` (β = 0 template, as `drape garment make`; a raw OBJ
/// is registered) — the same loading as `drape run` ([`crate::garment::BodyAssets::garment`]).
pub fn load_garment(model: &BodyModel, spec: &GarmentSpec) -> Result<LoadedGarment, SimulateError> {
    let assets = crate::garment::BodyAssets::new(model.clone());
    let lg = assets.garment(spec)?;
    Ok(LoadedGarment {
        garment: lg.garment,
        topology: lg.topology.topology.clone(),
        uv: lg.uv,
        body_uv: assets.body_uv().cloned(),
    })
}

pub fn fabric(name: &str) -> Result<Fabric, SimulateError> {
    Fabric::by_name(name).ok_or_else(|| SimulateError::Fabric(name.to_string()))
}

/// One sequence to simulate.
pub struct SimulateJob {
    pub model: Arc<BodyModel>,
    pub garment: Arc<LoadedGarment>,
    pub motion: Arc<Motion>,
    /// Motion frames to output (end exclusive).
    pub frames: Range<usize>,
    pub fabric: Fabric,
    pub config: SequenceConfig,
    /// The garment cache: .usdc, .usda, .usd, .glb, .pc2 or .obj (a folder of frames).
    pub out: PathBuf,
    /// Also write the posed body: in the same cache (USD, GLB) or beside a .pc2 as `STEM.body.pc2`.
    pub with_body: bool,
    /// Solver threads (the frames do not depend on it): all cores for one sequence, 1 where a data set
    /// already runs one sequence per core.
    pub threads: usize,
    /// A PNG contact sheet of this many frames spread evenly over the run (garment over body, front and
    /// side rows), written once the last frame is simulated.
    pub preview: Option<(PathBuf, usize)>,
}

/// What a finished run measured and wrote.
#[derive(Clone, Debug, Default)]
pub struct SimulateSummary {
    pub quality: SequenceQuality,
    pub files: Vec<PathBuf>,
}

/// Which meshes a cache sink writes.
#[derive(Clone, Copy, PartialEq)]
enum Parts {
    Garment,
    Body,
    Both,
}

/// Writes simulated frames to an animation cache; discards it on abort. Where the cache stores
/// velocities (USD) a frame is held until the next arrives, for its central difference.
struct CacheSink {
    path: PathBuf,
    writer: Option<Box<dyn AnimatedMeshWriter>>,
    parts: Parts,
    files: Arc<Mutex<Vec<PathBuf>>>,
    /// Frames per second, for velocities; `None`: the cache stores none.
    velocity_fps: Option<f64>,
    /// The points of the frame before the held one, and of the held one.
    before: Option<MeshPoints>,
    held: Option<MeshPoints>,
}

impl CacheSink {
    /// Write the frame of `garment` and `body` points, with (where the cache stores them) its
    /// velocities from `self.before` and `next`.
    fn put(&mut self, garment: &[[f32; 3]], body: &[[f32; 3]], next: Option<&MeshPoints>) -> Result<(), StageError> {
        let w = self
            .writer
            .as_mut()
            .ok_or_else(|| StageError::new(format!("{}: already finished", self.path.display())))?;
        let before = self.before.as_ref();
        let vel = |cur: &[[f32; 3]], pick: fn(&MeshPoints) -> &[[f32; 3]]| {
            self.velocity_fps
                .map(|fps| point_velocities(before.map(pick), cur, next.map(pick), fps))
        };
        let (gv, bv) = (vel(garment, |p| &p.garment), vel(body, |p| &p.body));
        let g = MeshFrame {
            velocities: gv.as_deref(),
            ..MeshFrame::points(garment)
        };
        let b = MeshFrame {
            velocities: bv.as_deref(),
            ..MeshFrame::points(body)
        };
        let frames: Vec<MeshFrame<'_>> = match self.parts {
            Parts::Garment => vec![g],
            Parts::Body => vec![b],
            Parts::Both => vec![g, b],
        };
        w.write_frame(&frames).map_err(StageError::new)
    }
}

fn as_arrays(p: &[glam::Vec3]) -> &[[f32; 3]] {
    // glam::Vec3 is #[repr(C)] of three f32: the same layout as [f32; 3].
    // SAFETY: same size, alignment 4 and field order; the slice length is unchanged.
    unsafe { std::slice::from_raw_parts(p.as_ptr().cast::<[f32; 3]>(), p.len()) }
}

impl Sink for CacheSink {
    type In = SimFrame;

    fn write(&mut self, _meta: &FrameMeta, f: &SimFrame) -> Result<(), StageError> {
        let (garment, body) = (as_arrays(&f.garment), as_arrays(&f.body));
        if self.velocity_fps.is_none() {
            return self.put(garment, body, None);
        }
        let cur = MeshPoints {
            garment: garment.to_vec(),
            body: body.to_vec(),
        };
        if let Some(h) = self.held.take() {
            self.put(&h.garment, &h.body, Some(&cur))?;
            self.before = Some(h);
        }
        self.held = Some(cur);
        Ok(())
    }

    fn finish(&mut self) -> Result<(), StageError> {
        if let Some(h) = self.held.take() {
            self.put(&h.garment, &h.body, None)?;
        }
        if let Some(w) = self.writer.take() {
            let files = w.finish().map_err(StageError::new)?;
            self.files
                .lock()
                .map_err(|_| StageError::new("files lock"))?
                .extend(files);
        }
        Ok(())
    }

    fn abort(&mut self) {
        if let Some(w) = self.writer.take() {
            w.abort();
        }
    }
}

fn mesh_desc(name: &str, points: usize, faces: &[[u32; 3]], uv: Option<&CornerUv>) -> MeshDesc {
    MeshDesc {
        name: name.into(),
        topology: MeshTopology {
            uvs: uv.map(uv_set),
            ..MeshTopology::triangles(points, faces)
        },
        has_normals: false,
        has_velocities: false,
    }
}

/// USD caches store velocities; PC2 and GLB do not.
fn stores_velocities(path: &Path) -> bool {
    UsdEncoding::from_path(path).is_some()
}

/// Build the graph of one sequence. The returned closure reads the summary once the graph has run.
pub fn simulate_graph(job: SimulateJob) -> Result<(Graph, impl FnOnce() -> SimulateSummary + use<>), SimulateError> {
    let SimulateJob {
        model,
        garment,
        motion,
        frames,
        fabric,
        config,
        out,
        with_body,
        threads,
        preview,
    } = job;
    if let Some((path, _)) = &preview
        && crate::output::OutputKind::of(path) != Some(crate::output::OutputKind::Png)
    {
        return Err(SimulateError::Output {
            path: path.clone(),
            message: "a preview is a .png contact sheet".into(),
        });
    }
    let g = &garment.garment;
    let kind = crate::output::Output::among(out.clone(), &crate::output::OutputKind::caches())
        .map_err(|e| SimulateError::Output {
            path: out.clone(),
            message: e.reason(),
        })?
        .kind();
    let mut sim = GarmentSim::new(model.clone(), &garment.topology, g, &[], &fabric, motion.fps, config)?;
    sim.set_threads(threads)?;
    let retarget = Retargeter::new(&model, &[], &motion)?;
    let facing = retarget.pose(&motion, frames.start).rotations[0];
    let provenance = provenance(
        &motion.source,
        [
            ("garment", g.name.clone()),
            ("draped_with", format!("simulation ({})", fabric.name)),
        ],
    );
    let velocity_fps = drape_formats::motion::standard_rate(motion.fps as f64);
    let meta = |meshes: Vec<MeshDesc>, path: &Path| CacheMeta {
        root_name: "Drape".into(),
        provenance: provenance.clone(),
        fps: velocity_fps,
        start_frame: frames.start as i64,
        meshes: meshes
            .into_iter()
            .map(|m| MeshDesc {
                has_velocities: stores_velocities(path),
                ..m
            })
            .collect(),
    };
    let garment_mesh = mesh_desc("garment", g.num_vertices(), &g.faces, garment.uv.as_ref());
    let body_mesh = mesh_desc("body", model.num_vertices(), &model.faces, garment.body_uv.as_ref());
    let files = Arc::new(Mutex::new(Vec::new()));
    let mut sinks = vec![];
    if with_body && kind != crate::output::OutputKind::Pc2 {
        let w = create_writer(&out, &meta(vec![garment_mesh, body_mesh], &out), None)?;
        sinks.push((out.clone(), w, Parts::Both));
    } else {
        let w = create_writer(&out, &meta(vec![garment_mesh], &out), None)?;
        sinks.push((out.clone(), w, Parts::Garment));
        if with_body {
            let p = body_cache_path(&out);
            match create_writer(&p, &meta(vec![body_mesh], &p), None) {
                Ok(w) => sinks.push((p, w, Parts::Body)),
                Err(e) => {
                    sinks.into_iter().for_each(|(_, w, _)| w.abort());
                    return Err(e.into());
                }
            }
        }
    }

    let total = frames.len() as u64;
    let (source_motion, mut next, end, fps) = (
        motion.clone(),
        frames.start,
        frames.end,
        drape_formats::motion::standard_rate(motion.fps as f64),
    );
    let source = source_fn(Some(total), move || {
        if next >= end {
            return Ok(None);
        }
        let k = (next - frames.start) as u32;
        let meta = FrameMeta::new(0, k, k as f64 / fps).with_last(next + 1 == end);
        let pose: BodyPose = retarget.pose(&source_motion, next);
        next += 1;
        Ok(Some((meta, pose)))
    });
    let mut sim = Some(sim);
    let quality = Arc::new(Mutex::new(SequenceQuality::default()));
    let q = quality.clone();
    let quality_sink = drape_pipeline::sink_fn(move |_: &FrameMeta, f: &SimFrame| {
        q.lock()
            .map_err(|_| StageError::new("quality lock"))?
            .add(&f.quality, f.stats.substeps);
        Ok(())
    });
    let builder = Graph::source("pose", source).transform(Spec::new("simulate").capacity(2), move |_| {
        // One worker: the cloth's state passes from frame to frame.
        let mut sim = sim.take();
        transform_fn(move |meta: &FrameMeta, pose: BodyPose| {
            let s = sim
                .as_mut()
                .ok_or_else(|| StageError::new("the simulator runs one worker"))?;
            let f = s.advance(&pose).map_err(StageError::new)?;
            if f.garment.iter().any(|p| !p.is_finite()) {
                return Err(StageError::new(format!("{meta}: the garment is not finite")));
            }
            Ok(f)
        })
    });
    let mut set = builder.sink(SinkSpec::new("quality"), quality_sink);
    for (path, writer, parts) in sinks {
        let name = if parts == Parts::Body { "body cache" } else { "cache" };
        set = set.sink(
            SinkSpec::new(name),
            CacheSink {
                velocity_fps: stores_velocities(&path).then_some(velocity_fps),
                path,
                writer: Some(writer),
                parts,
                files: files.clone(),
                before: None,
                held: None,
            },
        );
    }
    if let Some((path, count)) = preview {
        set = set.sink(
            SinkSpec::new("preview"),
            PreviewSheet {
                path,
                count,
                total: frames.len(),
                facing,
                model: model.clone(),
                garment: garment.clone(),
                picked: Vec::new(),
                files: files.clone(),
            },
        );
    }
    let graph = set.build()?;
    let summary = move || SimulateSummary {
        quality: quality.lock().map(|q| *q).unwrap_or_default(),
        files: files.lock().map(|f| f.clone()).unwrap_or_default(),
    };
    Ok((graph, summary))
}

/// Keeps a few evenly spread frames and draws them as a contact sheet when the run finishes (nothing is
/// written for a run that fails or is cancelled).
struct PreviewSheet {
    path: PathBuf,
    count: usize,
    /// Frames in the run.
    total: usize,
    /// The first frame's root rotation: the views are fixed from it.
    facing: glam::Quat,
    model: Arc<BodyModel>,
    garment: Arc<LoadedGarment>,
    /// The frames kept so far.
    picked: Vec<crate::sinks::preview::Picked>,
    files: Arc<Mutex<Vec<PathBuf>>>,
}

impl Sink for PreviewSheet {
    type In = SimFrame;

    fn write(&mut self, meta: &FrameMeta, f: &SimFrame) -> Result<(), StageError> {
        if crate::sinks::preview::picked(meta.frame as usize, self.total, self.count) {
            let centre = f.body.iter().copied().sum::<glam::Vec3>() / f.body.len().max(1) as f32;
            self.picked.push((centre, f.garment.clone(), f.body.clone()));
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), StageError> {
        let sheet = crate::sinks::preview::draw_sheet(
            &self.picked,
            &self.model.faces,
            &self.garment.garment.faces,
            self.facing,
        );
        crate::sinks::preview::write_sheet(&sheet, &self.path).map_err(StageError::new)?;
        self.files
            .lock()
            .map_err(|_| StageError::new("files lock"))?
            .push(self.path.clone());
        Ok(())
    }
}

/// A data set to simulate: every motion × garment × fabric.
pub struct DatasetJob {
    pub model: Arc<BodyModel>,
    /// The body's name, recorded in the index.
    pub body_name: String,
    pub motions: Vec<PathBuf>,
    pub garments: Vec<GarmentSpec>,
    pub fabrics: Vec<String>,
    pub out: PathBuf,
    /// Parallel items (threads), each a one-worker simulation graph.
    pub jobs: usize,
    pub config: SequenceConfig,
    /// All of it, or one farm step's part.
    pub mode: DatasetMode,
}

/// Motion file extensions a data set reads from a folder.
pub const MOTION_EXTENSIONS: [&str; 6] = ["txt", "npz", "bvh", "glb", "gltf", "mat"];

/// The motions of a data set: every motion file in the folder `path` (sorted), or `path` itself.
pub fn motion_files(path: &Path) -> Result<Vec<PathBuf>, SimulateError> {
    if !path.is_dir() {
        return Ok(vec![path.to_path_buf()]);
    }
    let mut m: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(|e| io_err(path, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| MOTION_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
        })
        .collect();
    m.sort();
    if m.is_empty() {
        return Err(io_err(path, "no motion files in it"));
    }
    Ok(m)
}

/// The id of every item of a data set, in plan order (motion × garment × fabric).
pub fn item_ids(motions: &[PathBuf], garments: &[GarmentSpec], fabrics: &[String]) -> Vec<String> {
    let mut ids = Vec::new();
    for m in motions {
        for g in garments {
            for f in fabrics {
                let key = ItemKey {
                    motion: m.to_string_lossy().into_owned(),
                    garment: match g {
                        GarmentSpec::Kind(..) => g.to_string(),
                        GarmentSpec::Obj(p) => p.to_string_lossy().into_owned(),
                    },
                    fabric: f.clone(),
                };
                ids.push(key.id());
            }
        }
    }
    ids
}

/// Which part of a data set a run does. A farm runs one item per task (a simulation steps frame after
/// frame, so an item cannot be cut in time), after a task that writes the shared garment files and
/// before one that writes the index: concurrent tasks then never write the same file.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum DatasetMode {
    /// Garments, every item not complete yet, the index.
    #[default]
    All,
    /// Only the garment templates (`garments/`).
    Garments,
    /// Only the item with this id (`MOTION__GARMENT__FABRIC`); the garments must be there, no index.
    Item(String),
    /// Only the index, of the items complete and verified; the others are listed as failed.
    Index,
}

/// What happened to one item.
#[derive(Clone, Debug)]
pub enum ItemOutcome {
    Done(ItemRecord),
    /// Complete from an earlier run, verified.
    Skipped(ItemRecord),
    Failed(FailedItem),
}

/// The result of a data-set run; the index is written either way.
#[derive(Clone, Debug)]
pub struct DatasetReport {
    pub index: PathBuf,
    pub outcomes: Vec<ItemOutcome>,
}

impl DatasetReport {
    pub fn failed(&self) -> usize {
        self.outcomes
            .iter()
            .filter(|o| matches!(o, ItemOutcome::Failed(_)))
            .count()
    }
}

struct DatasetItem {
    key: ItemKey,
    motion: usize,
    garment: usize,
    fabric: Fabric,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> SimulateError {
    SimulateError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Run a data set: plan the items, skip the verified complete ones, simulate the rest on `jobs` threads
/// (an item that fails is listed and the others go on), then write `index.json`. `on_item` is called as
/// each item ends (for progress lines). Cancelling stops the running items (their files are discarded)
/// and starts no more; the index then lists what is complete.
pub fn run_dataset(
    job: DatasetJob,
    cancel: &CancelToken,
    on_item: impl Fn(&ItemOutcome) + Sync,
) -> Result<DatasetReport, SimulateError> {
    let items_dir = job.out.join("items");
    let garments_dir = job.out.join("garments");
    for d in [&items_dir, &garments_dir] {
        std::fs::create_dir_all(d).map_err(|e| io_err(d, e))?;
    }
    // Fabrics and garments first: a typo fails the run before any simulation starts.
    let fabrics: Vec<Fabric> = job.fabrics.iter().map(|f| fabric(f)).collect::<Result<_, _>>()?;
    let mut garments = Vec::new();
    for spec in &job.garments {
        let lg = load_garment(&job.model, spec)?;
        let path = match job.mode {
            DatasetMode::All | DatasetMode::Garments => {
                file::write(&garments_dir, &lg.garment, &lg.topology, None, &[], None)?
            }
            // Written by the garments task; a task never rewrites what another may be reading.
            DatasetMode::Item(_) | DatasetMode::Index => {
                let p = garments_dir.join(format!("{}.obj", lg.garment.name));
                if !p.is_file() {
                    return Err(io_err(&p, "missing: run the data set's garments step first"));
                }
                p
            }
        };
        let rel = path
            .strip_prefix(&job.out)
            .map_or_else(|_| path.clone(), Path::to_path_buf);
        garments.push((spec.clone(), Arc::new(lg), rel.to_string_lossy().into_owned()));
    }
    let mut plan = Vec::new();
    for (m, motion) in job.motions.iter().enumerate() {
        for (g, (spec, ..)) in garments.iter().enumerate() {
            for f in &fabrics {
                plan.push(DatasetItem {
                    key: ItemKey {
                        motion: motion.to_string_lossy().into_owned(),
                        garment: match spec {
                            GarmentSpec::Kind(..) => spec.to_string(),
                            GarmentSpec::Obj(p) => p.to_string_lossy().into_owned(),
                        },
                        fabric: f.name.clone(),
                    },
                    motion: m,
                    garment: g,
                    fabric: f.clone(),
                });
            }
        }
    }
    if job.mode == DatasetMode::Garments {
        return Ok(DatasetReport {
            index: job.out.join(dataset::INDEX_FILE),
            outcomes: Vec::new(),
        });
    }
    if let DatasetMode::Item(id) = &job.mode {
        let ids: Vec<String> = plan.iter().map(|i| i.key.id()).collect();
        plan.retain(|i| i.key.id() == *id);
        if plan.is_empty() {
            return Err(io_err(
                &job.out,
                format!("no item `{id}` in this data set (its items: {})", ids.join(", ")),
            ));
        }
    }
    let motions: Vec<Mutex<Option<Arc<Motion>>>> = job.motions.iter().map(|_| Mutex::new(None)).collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let outcomes: Mutex<Vec<(usize, ItemOutcome)>> = Mutex::new(Vec::new());
    // Cores left over when there are fewer items than workers go to each item's solver.
    let workers = job.jobs.max(1).min(plan.len().max(1));
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let item_threads = (cores / workers).max(1);
    let run_item = |item: &DatasetItem| -> Result<ItemOutcome, String> {
        let id = item.key.id();
        // Motions are read once, by the first item that needs one.
        let motion = {
            let mut slot = motions[item.motion].lock().map_err(|_| "motion lock".to_string())?;
            match &*slot {
                Some(m) => m.clone(),
                None => {
                    let m = Arc::new(read_motion(&job.motions[item.motion]).map_err(|e| e.to_string())?);
                    *slot = Some(m.clone());
                    m
                }
            }
        };
        let frames = 0..motion.frames();
        let record_path = items_dir.join(format!("{id}.json"));
        if let Ok(rec) = dataset::read_json::<ItemRecord>(&record_path)
            && dataset::verify_item(&job.out, &rec, &item.key, frames.start, frames.len()).is_ok()
        {
            return Ok(ItemOutcome::Skipped(rec));
        }
        if job.mode == DatasetMode::Index {
            return Err(format!("{id}: not complete (its simulate task has not run or failed)"));
        }
        // Not complete: whatever is there is stale or partial and is replaced.
        let _ = std::fs::remove_file(&record_path);
        let (_, garment, template) = &garments[item.garment];
        let out = items_dir.join(format!("{id}.pc2"));
        let (graph, summary) = simulate_graph(SimulateJob {
            model: job.model.clone(),
            garment: garment.clone(),
            motion: motion.clone(),
            frames: frames.clone(),
            fabric: item.fabric.clone(),
            config: job.config.clone(),
            out: out.clone(),
            with_body: false,
            threads: item_threads,
            preview: None,
        })
        .map_err(|e| e.to_string())?;
        graph.run_with(cancel, |_| {}).map_err(|e| e.to_string())?;
        let s = summary();
        let record = ItemRecord {
            id: id.clone(),
            key: item.key.clone(),
            frames: frames.len(),
            first_frame: frames.start,
            fps: motion.fps,
            vertices: garment.garment.num_vertices(),
            output: format!("items/{id}.pc2"),
            template: template.clone(),
            quality: s.quality,
        };
        dataset::write_json_atomic(&record_path, &record).map_err(|e| e.to_string())?;
        Ok(ItemOutcome::Done(record))
    };
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    if cancel.is_cancelled() {
                        return;
                    }
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(item) = plan.get(i) else { return };
                    let outcome = run_item(item).unwrap_or_else(|error| {
                        ItemOutcome::Failed(FailedItem {
                            id: item.key.id(),
                            key: item.key.clone(),
                            error,
                        })
                    });
                    // A cancelled item is not a failure of the item: it is simply not done.
                    if cancel.is_cancelled() && matches!(outcome, ItemOutcome::Failed(_)) {
                        return;
                    }
                    on_item(&outcome);
                    if let Ok(mut o) = outcomes.lock() {
                        o.push((i, outcome));
                    }
                }
            });
        }
    });
    let mut outcomes = outcomes.into_inner().unwrap_or_else(|e| e.into_inner());
    outcomes.sort_by_key(|(i, _)| *i);
    let outcomes: Vec<ItemOutcome> = outcomes.into_iter().map(|(_, o)| o).collect();
    let (mut items, mut failed) = (vec![], vec![]);
    for o in &outcomes {
        match o {
            ItemOutcome::Done(r) | ItemOutcome::Skipped(r) => items.push(r.clone()),
            ItemOutcome::Failed(f) => failed.push(f.clone()),
        }
    }
    let index = job.out.join(dataset::INDEX_FILE);
    // One item's task leaves the index to the index task (concurrent tasks would each list only theirs).
    if !matches!(job.mode, DatasetMode::Item(_)) {
        dataset::write_json_atomic(&index, &DatasetIndex::new(job.body_name.clone(), items, failed))?;
    }
    if cancel.is_cancelled() {
        return Err(PipelineError::Cancelled.into());
    }
    Ok(DatasetReport { index, outcomes })
}
