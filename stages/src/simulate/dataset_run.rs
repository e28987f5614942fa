//! A data set of simulations: every motion × garment × fabric item on a pool of threads, resumable.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use super::{GarmentSpec, SimulateError, SimulateJob, fabric, load_garment, simulate_graph};
use drape_body::BodyModel;
use drape_body::garment::file;
use drape_formats::motion::{Motion, read_motion};
use drape_pipeline::{CancelToken, PipelineError};
use drape_sim::dataset::{self, DatasetIndex, FailedItem, ItemKey, ItemRecord};
use drape_sim::{Fabric, SequenceConfig};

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

/// Why one item of a data-set run failed: recorded in the index (`FailedItem::error`) and printed.
#[derive(Debug, thiserror::Error)]
enum ItemError {
    #[error("another worker panicked holding the motion cache")]
    Lock,
    #[error(transparent)]
    Motion(#[from] drape_formats::motion::MotionError),
    #[error("{0}: not complete (its simulate task has not run or failed)")]
    NotComplete(String),
    #[error(transparent)]
    Simulate(#[from] SimulateError),
    #[error(transparent)]
    Graph(#[from] PipelineError),
    #[error(transparent)]
    Dataset(#[from] dataset::DatasetError),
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
    let run_item = |item: &DatasetItem| -> Result<ItemOutcome, ItemError> {
        let id = item.key.id();
        // Motions are read once, by the first item that needs one.
        let motion = {
            let mut slot = motions[item.motion].lock().map_err(|_| ItemError::Lock)?;
            match &*slot {
                Some(m) => m.clone(),
                None => {
                    let m = Arc::new(read_motion(&job.motions[item.motion])?);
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
            return Err(ItemError::NotComplete(id));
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
        })?;
        // Its own token: a failing item's graph cancels it to stop its stages, which must not read
        // as the user cancelling the whole run (a full disk was reported as "cancelled").
        graph.run_with(&cancel.child(), |_| {})?;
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
        dataset::write_json_atomic(&record_path, &record)?;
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
                            error: error.to_string(),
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
