//! `drape batch JOB.toml`: many motions × garments × samples through one graph.
//!
//! Every item writes `OUT/ITEM.EXT` per format and, once all of them are final, the manifest
//! `OUT/ITEM.done.json`: the item's settings fingerprint and every file's size and FNV-1a 64 hash. On a
//! re-run an item is skipped only when its manifest matches the job and every file still matches it;
//! a file without a manifest is never trusted (it is rewritten). Writers write hidden temporaries and
//! rename them, so an interrupted run leaves complete items and temporaries, never a partial file under
//! a final name. One batch at a time per output folder (a lock file says who holds it).
//!
//! The job file (paths relative to it; see `samples/jobs/example.toml`):
//! ```toml
//! out = "out/example"              # output folder
//! formats = ["usdc", "glb"]        # one file per format per item: usdc usda usd glb pc2 obj png
//! garments = ["t-shirt", "dress"]  # built-in kinds or garment OBJs
//! baseline = true                  # or: model = "path/to/checkpoint"
//! # levels = 4, seed = 0, samples = 1, with_body = false, clip_frames = 250, device = "cpu",
//! # push_out_mm = 4.0 (or push_out = false), betas = [], body = "my.dbody"
//!
//! [report]                         # optional: ITEM.report.json per item, report.json for the job
//! max_mean_strain_pct = 25.0       # max_inside_pct, max_mean_strain_pct, max_edge_strain_pct,
//! max_jitter = "off"               # max_jitter: a number or "off" (absent: drape run's default)
//!
//! [[motions]]
//! path = "../motions/humanoid3d_walk.txt"
//! frames = "0..60"                 # optional, end exclusive (counted at `fps` where given)
//! name = "walk"                    # optional, default the file stem
//! fps = 24.0                       # optional: resampled to this rate (`retime = true`: replayed at it)
//! ```

use std::collections::BTreeSet;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, DrapeSettings, RunConfig, Upscale, check_samples, relative_to};
use crate::error::PathIo;
use crate::garment::GarmentSpec;
use crate::graph_file::{GraphFile, GraphShape};
use crate::output::{Output, OutputKind};
use crate::report::GivenThresholds;
use crate::sequence::{FrameRange, RateChange, SequenceSpec};
use crate::sinks::completion::CompletedSequence;
use crate::sinks::metrics::SequenceMetrics;

/// Why a batch could not run, or an item's completion could not be recorded (the item's outputs are
/// then not vouched for by a manifest, and a rerun drapes it again).
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// The out folder, the lock or an output being hashed for the manifest.
    #[error(transparent)]
    Io(#[from] crate::error::PathIo),
    /// Another batch that is still running holds the out folder's lock.
    #[error("{}: another batch (pid {pid}) is writing to this folder", out.display())]
    Locked { out: PathBuf, pid: String },
    /// The lock file came and went twice while we tried to take it.
    #[error("{}: could not take the lock", path.display())]
    LockRace { path: PathBuf },
    /// A manifest could not be written.
    #[error(transparent)]
    Write(#[from] drape_formats::atomic::WriteError),
    /// A quality report could not be written or read back.
    #[error(transparent)]
    Report(#[from] drape_sim::dataset::DatasetError),
    /// An item's report file holds no shot.
    #[error("{}: no shot in the report", path.display())]
    EmptyReport { path: PathBuf },
    /// The graph reported a sequence the batch did not ask for.
    #[error("unknown item {0}")]
    UnknownItem(String),
    /// The graph could not be built.
    #[error(transparent)]
    Graph(#[from] drape_pipeline::PipelineError),
}

/// Why an item is not complete from an earlier run (printed in the log; the item is draped again).
#[derive(Debug, thiserror::Error)]
pub enum Incomplete {
    #[error("no manifest")]
    NoManifest,
    #[error("{}: unreadable: {message}", path.display())]
    Unreadable { path: PathBuf, message: String },
    #[error("its settings changed")]
    SettingsChanged,
    #[error("{} is not in its manifest", path.display())]
    NotListed { path: PathBuf },
    #[error("{} changed since it was written", path.display())]
    Changed { path: PathBuf },
    #[error(transparent)]
    Io(#[from] crate::error::PathIo),
}

/// A job file as written.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JobFile {
    pub out: PathBuf,
    pub formats: Vec<String>,
    pub garments: Vec<String>,
    pub motions: Vec<JobMotion>,
    #[serde(default)]
    pub baseline: bool,
    #[serde(default)]
    pub model: Option<PathBuf>,
    #[serde(default)]
    pub levels: Option<usize>,
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "one")]
    pub samples: usize,
    #[serde(default)]
    pub with_body: bool,
    #[serde(default)]
    pub clip_frames: Option<usize>,
    #[serde(default = "cpu")]
    pub device: String,
    /// A graph file (relative to the job file): its stages and their settings; it then owns
    /// `levels`, `push_out`, `push_out_mm`, `clip_frames` and `preview_frames`.
    #[serde(default)]
    pub graph: Option<PathBuf>,
    #[serde(default)]
    pub push_out: Option<bool>,
    #[serde(default)]
    pub push_out_mm: Option<f32>,
    #[serde(default)]
    pub betas: Vec<f32>,
    #[serde(default)]
    pub body: Option<PathBuf>,
    #[serde(default)]
    pub preview_frames: Option<usize>,
    /// `[report]`: a quality report per item (`OUT/ITEM.report.json`, listed in its manifest) and for
    /// the job (`OUT/report.json`, every item judged again against these thresholds); a failed verdict
    /// exits with status 3. Keys as `drape run`'s flags: `max_inside_pct`, `max_mean_strain_pct`,
    /// `max_edge_strain_pct`, `max_jitter`, each a number or `"off"`.
    #[serde(default)]
    pub report: Option<GivenThresholds>,
}

fn one() -> usize {
    1
}
fn cpu() -> String {
    "cpu".into()
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JobMotion {
    pub path: PathBuf,
    #[serde(default)]
    pub frames: FrameRange,
    /// Write the caches at this rate: the motion resampled to it (or, with `retime`, its frames
    /// played at it); absent: the motion's own rate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fps: Option<f64>,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub retime: bool,
    #[serde(default)]
    pub name: Option<String>,
}

/// Why a job file cannot run; names the file and the field.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error("{path}: {message}")]
    Read { path: PathBuf, message: String },
    #[error("{path}: {field}: {message}")]
    Field {
        path: PathBuf,
        field: &'static str,
        message: String,
    },
}

/// A job with its paths resolved against the job file's folder, expanded into items: its
/// [`RunConfig`] (one item per sequence).
#[derive(Clone, Debug)]
pub struct Job {
    pub file: PathBuf,
    pub out: PathBuf,
    /// The output kinds of every item, as `formats` names them.
    pub formats: Vec<OutputKind>,
    pub config: RunConfig,
}

impl Job {
    pub fn read(path: &Path) -> Result<Job, JobError> {
        let text = drape_formats::limits::read_text_limited(path, "job file", drape_formats::limits::SETTINGS_BYTES)
            .map_err(|e| JobError::Read {
                path: path.into(),
                message: e.to_string(),
            })?;
        Job::parse(path, &text)
    }

    /// The items: one sequence of the run each.
    pub fn items(&self) -> &[SequenceSpec] {
        &self.config.sequences
    }

    pub fn parse(path: &Path, text: &str) -> Result<Job, JobError> {
        let spec: JobFile = toml::from_str(text).map_err(|e| JobError::Read {
            path: path.into(),
            message: e.to_string(),
        })?;
        let field = |field: &'static str, message: String| JobError::Field {
            path: path.into(),
            field,
            message,
        };
        let base = path.parent().unwrap_or(Path::new("")).to_path_buf();
        let rel = |p: &Path| relative_to(&base, p);
        // Every field is taken apart here, so a new one cannot be forgotten by the run config.
        let JobFile {
            out,
            formats,
            garments,
            motions,
            baseline,
            model,
            levels,
            seed,
            samples,
            with_body,
            clip_frames,
            device,
            graph,
            push_out,
            push_out_mm,
            betas,
            body,
            preview_frames,
            report,
        } = spec;
        if formats.is_empty() {
            return Err(field("formats", "give at least one format".into()));
        }
        let mut kinds = Vec::new();
        for f in &formats {
            let Some(kind) = OutputKind::parse(f) else {
                return Err(field(
                    "formats",
                    format!("unknown format `{f}` (expected {})", OutputKind::list(&OutputKind::ALL)),
                ));
            };
            kinds.push(kind);
        }
        if garments.is_empty() {
            return Err(field("garments", "give at least one garment".into()));
        }
        if motions.is_empty() {
            return Err(field("motions", "give at least one [[motions]] entry".into()));
        }
        let graph = match graph {
            None => None,
            Some(g) => {
                let owned = [
                    ("levels", levels.is_some()),
                    ("push_out", push_out.is_some()),
                    ("push_out_mm", push_out_mm.is_some()),
                    ("clip_frames", clip_frames.is_some()),
                    ("preview_frames", preview_frames.is_some()),
                ];
                if let Some((key, _)) = owned.iter().find(|(_, given)| *given) {
                    return Err(field(
                        key,
                        format!("the graph file {} sets it: give it there", g.display()),
                    ));
                }
                Some(GraphFile::read(&rel(&g)).map_err(|e| field("graph", e.to_string()))?)
            }
        };
        let defaults = DrapeSettings::default();
        let drape = DrapeSettings {
            baseline,
            model: model.as_deref().map(rel),
            levels,
            upscale: Upscale::Learned,
            body: body.as_deref().map(rel),
            betas,
            with_body,
            clip_frames,
            push_out: push_out.unwrap_or(defaults.push_out),
            push_out_mm: push_out_mm.unwrap_or(defaults.push_out_mm),
            preview_frames: preview_frames.unwrap_or(defaults.preview_frames),
            report: report.is_some(),
            after_skin: defaults.after_skin.clone(),
        };
        let config_err = |e: ConfigError| field(e.field, e.message);
        drape.validate().map_err(config_err)?;
        check_samples(samples, baseline).map_err(config_err)?;
        let garments = garments
            .iter()
            .map(|g| {
                let parsed = GarmentSpec::parse(g).map_err(|e| field("garments", e.to_string()))?;
                Ok(match parsed {
                    GarmentSpec::Obj(p) => GarmentSpec::Obj(rel(&p)),
                    k => k,
                })
            })
            .collect::<Result<Vec<_>, JobError>>()?;
        let out = rel(&out);
        let mut items = Vec::new();
        let mut names = BTreeSet::new();
        for m in &motions {
            let rate = match (m.fps, m.retime) {
                (Some(fps), retime) => {
                    let r = RateChange { fps, retime };
                    r.check()
                        .map_err(|e| field("fps", format!("{}: {e}", m.path.display())))?;
                    Some(r)
                }
                (None, true) => {
                    return Err(field(
                        "retime",
                        format!("{}: give the `fps` to retime to", m.path.display()),
                    ));
                }
                (None, false) => None,
            };
            let mname = m.name.clone().unwrap_or_else(|| {
                m.path
                    .file_stem()
                    .map_or_else(|| "motion".into(), |s| s.to_string_lossy().into_owned())
            });
            for g in &garments {
                for k in 0..samples {
                    let mut name = format!("{mname}_{}", g.name());
                    if samples > 1 {
                        name.push_str(&format!("_s{k}"));
                    }
                    if let Err(e) = drape_formats::names::check_file_name("item name", &name) {
                        return Err(field(
                            "motions",
                            format!("{e} (from the motion's `name` or file stem and the garment's)"),
                        ));
                    }
                    if !names.insert(name.clone()) {
                        return Err(field(
                            "motions",
                            format!("two items are both named `{name}`: give the motions distinct `name`s"),
                        ));
                    }
                    items.push(SequenceSpec {
                        outputs: kinds
                            .iter()
                            .map(|k| Output::among(out.join(format!("{name}.{k}")), &[*k]).expect("named for its kind"))
                            .collect(),
                        name,
                        motion: rel(&m.path),
                        garment: g.clone(),
                        frames: m.frames,
                        seed: seed + k as u64,
                        rate,
                    });
                }
            }
        }
        let mut config = RunConfig {
            sequences: items,
            drape,
            device,
            thresholds: report.unwrap_or_default(),
            clean_temporaries: true,
            graph: GraphShape::default(),
        };
        if let Some(g) = &graph {
            g.apply(&mut config).map_err(config_err)?;
        }
        config.validate().map_err(config_err)?;
        Ok(Job {
            file: path.into(),
            out,
            formats: kinds,
            config,
        })
    }

    /// The settings an item's outputs depend on, as a fingerprint stored in its manifest: a change to
    /// any of them makes the item run again ([`RunConfig::fingerprint`]).
    pub fn fingerprint(&self, item: &SequenceSpec) -> String {
        self.config.fingerprint(item)
    }

    pub fn manifest_path(&self, item: &SequenceSpec) -> PathBuf {
        self.out.join(format!("{}.done.json", item.name))
    }

    /// `OUT/ITEM.report.json`, with `[report]`.
    pub fn report_path(&self, item: &SequenceSpec) -> PathBuf {
        self.out.join(format!("{}.report.json", item.name))
    }

    /// `OUT/report.json`: every item's shot, judged against the job's thresholds.
    pub fn job_report_path(&self) -> PathBuf {
        self.out.join("report.json")
    }

    /// What the item's completion writes: with `[report]` its quality report first (so that the
    /// manifest lists and hashes it), then the manifest.
    pub fn complete_item(&self, item: &SequenceSpec, done: &CompletedSequence) -> Result<(), BatchError> {
        if !self.config.drape.report {
            return self.write_manifest(item, done);
        }
        let path = self.report_path(item);
        let r = crate::report::report(std::slice::from_ref(done), &self.config.thresholds.resolve());
        drape_sim::dataset::write_json_atomic(&path, &r)?;
        let mut with_report = done.clone();
        with_report.files.push(path);
        self.write_manifest(item, &with_report)
    }

    /// The job's report: the shots draped now and, for items complete from an earlier run, the shot
    /// of their report file; all judged against the job's thresholds. `None` without `[report]`.
    pub fn job_report(&self, done: &[CompletedSequence]) -> Option<Result<crate::report::QualityReport, BatchError>> {
        if !self.config.drape.report {
            return None;
        }
        let t = self.config.thresholds.resolve();
        let mut shots = Vec::new();
        for item in self.items() {
            if let Some(c) = done.iter().find(|c| c.name == item.name) {
                shots.push(crate::report::shot(c, &t));
            } else if self.manifest_path(item).is_file() {
                let path = self.report_path(item);
                let r: Result<crate::report::QualityReport, _> = drape_sim::dataset::read_json(&path);
                match r.map(|r| r.shots.into_iter().next()) {
                    Ok(Some(s)) => shots.push(s),
                    Ok(None) => return Some(Err(BatchError::EmptyReport { path })),
                    Err(e) => return Some(Err(e.into())),
                }
            }
        }
        Some(Ok(crate::report::judge(shots, &t)))
    }
}

/// FNV-1a 64: a fast content hash for "is this the file we wrote" (not a security hash).
pub(crate) const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
pub(crate) fn fnv1a(bytes: &[u8], mut h: u64) -> u64 {
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// One file of a manifest.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FileRecord {
    pub path: PathBuf,
    pub bytes: u64,
    pub fnv1a64: String,
}

/// What an item's manifest holds.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    pub item: String,
    pub fingerprint: String,
    pub files: Vec<FileRecord>,
    pub metrics: Option<SequenceMetrics>,
}

/// Every plain file under `path` (itself if a file; OBJ outputs are folders), sorted.
pub(crate) fn files_under(path: &Path) -> std::io::Result<Vec<PathBuf>> {
    if path.is_dir() {
        let mut v = Vec::new();
        for e in std::fs::read_dir(path)? {
            v.extend(files_under(&e?.path())?);
        }
        v.sort();
        Ok(v)
    } else {
        Ok(vec![path.to_path_buf()])
    }
}

pub(crate) fn record(path: &Path) -> std::io::Result<FileRecord> {
    let mut h = FNV_OFFSET;
    let mut f = std::fs::File::open(path)?;
    let mut buf = vec![0u8; 1 << 20];
    let mut bytes = 0u64;
    loop {
        let n = std::io::Read::read(&mut f, &mut buf)?;
        if n == 0 {
            break;
        }
        h = fnv1a(&buf[..n], h);
        bytes += n as u64;
    }
    Ok(FileRecord {
        path: path.into(),
        bytes,
        fnv1a64: format!("{h:016x}"),
    })
}

impl Job {
    /// Write the manifest of a completed item (atomically: temporary, fsync, rename).
    pub fn write_manifest(&self, item: &SequenceSpec, done: &CompletedSequence) -> Result<(), BatchError> {
        let mut files = Vec::new();
        for f in &done.files {
            for p in files_under(f).map_err(PathIo::at(f))? {
                files.push(record(&p).map_err(PathIo::at(&p))?);
            }
        }
        let m = Manifest {
            item: item.name.clone(),
            fingerprint: self.fingerprint(item),
            files,
            metrics: done.metrics.clone(),
        };
        let path = self.manifest_path(item);
        let text = serde_json::to_string_pretty(&m).expect("manifest serialises");
        Ok(drape_formats::atomic::write_bytes(&path, text.as_bytes())?)
    }

    /// Is `item` complete from an earlier run: a manifest that matches this job's settings, and every
    /// file it lists present with the same size and hash? Returns why not, for the log.
    pub fn check_complete(&self, item: &SequenceSpec) -> Result<Manifest, Incomplete> {
        let path = self.manifest_path(item);
        let text = std::fs::read_to_string(&path).map_err(|_| Incomplete::NoManifest)?;
        let m: Manifest = serde_json::from_str(&text).map_err(|e| Incomplete::Unreadable {
            path: path.clone(),
            message: e.to_string(),
        })?;
        if m.fingerprint != self.fingerprint(item) {
            return Err(Incomplete::SettingsChanged);
        }
        for out in &item.outputs {
            let want = out.written_root();
            if !m.files.iter().any(|f| f.path.starts_with(&want)) {
                return Err(Incomplete::NotListed { path: want });
            }
        }
        for f in &m.files {
            let now = record(&f.path).map_err(PathIo::at(&f.path))?;
            if now != *f {
                return Err(Incomplete::Changed { path: f.path.clone() });
            }
        }
        Ok(m)
    }
}

/// What a batch run did: the items complete from an earlier run, those draped now, those that failed
/// (each alone, with its error), and the job's quality report (written with `[report]`).
pub struct BatchOutcome {
    pub items: usize,
    /// Hidden temporaries an interrupted run had left in the out folder, removed first.
    pub cleaned: usize,
    pub skipped: Vec<Manifest>,
    pub done: Vec<CompletedSequence>,
    pub failed: Vec<crate::sequence::SequenceError>,
    /// With `[report]`: `OUT/report.json`, written (`None` without `[report]`, or when the run broke).
    pub report: Option<Result<crate::report::QualityReport, BatchError>>,
    /// The graph's run (an error: cancelled or broken; the complete items stay complete).
    pub run: Result<drape_pipeline::RunReport, drape_pipeline::PipelineError>,
}

impl BatchOutcome {
    /// The error a caller exits with: the graph's, else the failed items'.
    pub fn error(&self) -> Option<String> {
        if let Err(e) = &self.run {
            return Some(e.to_string());
        }
        if self.failed.is_empty() {
            return None;
        }
        let names: Vec<&str> = self.failed.iter().map(|f| f.sequence.as_str()).collect();
        Some(format!(
            "{} of {} items failed: {} (the others completed)",
            names.len(),
            self.items,
            names.join(", ")
        ))
    }
}

/// Run a batch: take the out folder's lock, skip the items complete from an earlier run (unless
/// `force`), drape the rest through one graph that `run` runs (with the caller's progress and
/// cancel token), write each item's manifest as it completes and, with `[report]`, the job's report
/// before the lock is released. `prepared` is the job's config made ready (`RunConfig::prepare`).
pub fn run_batch(
    job: &Job,
    force: bool,
    prepared: crate::config::Prepared,
    on_start: impl FnOnce(usize, usize),
    run: impl FnOnce(drape_pipeline::Graph) -> Result<drape_pipeline::RunReport, drape_pipeline::PipelineError>,
) -> Result<BatchOutcome, BatchError> {
    let lock = OutLock::take(&job.out)?;
    let cleaned = lock.clean_temporaries();
    let mut todo: Vec<SequenceSpec> = Vec::new();
    let mut skipped = Vec::new();
    for item in job.items() {
        match (force, job.check_complete(item)) {
            (false, Ok(m)) => skipped.push(m),
            (_, _) => todo.push(item.clone()),
        }
    }
    on_start(skipped.len(), todo.len());
    let by_name: std::collections::HashMap<String, SequenceSpec> =
        todo.iter().map(|i| (i.name.clone(), i.clone())).collect();
    let manifest_job = job.clone();
    let on_complete: crate::drape::OnComplete = Box::new(move |seq, done| {
        let item = by_name
            .get(seq.name())
            .ok_or_else(|| BatchError::UnknownItem(seq.name().to_string()))?;
        Ok(manifest_job.complete_item(item, done)?)
    });
    let built = crate::drape::build(todo, prepared.run, &prepared.graph, Some(on_complete))?;
    let result = run(built.graph);
    let done = built.completion.completed();
    let failed = std::mem::take(&mut built.log.lock().expect("run log").failed);
    // The job's report covers every complete item (a failed one has no shot to judge); not for a
    // run that was cancelled or broke.
    let report = match job.job_report(&done).filter(|_| result.is_ok()) {
        Some(Ok(r)) => Some(
            drape_sim::dataset::write_json_atomic(&job.job_report_path(), &r)
                .map(|_| r)
                .map_err(BatchError::from),
        ),
        other => other,
    };
    drop(lock);
    Ok(BatchOutcome {
        items: job.items().len(),
        cleaned,
        skipped,
        done,
        failed,
        report,
        run: result,
    })
}

/// The output folder's lock: one batch at a time writes there. A lock left by a process that is gone
/// (killed) is taken over.
pub struct OutLock {
    path: PathBuf,
}

impl OutLock {
    pub fn take(out: &Path) -> Result<OutLock, BatchError> {
        std::fs::create_dir_all(out).map_err(PathIo::at(out))?;
        let path = out.join(".drape-batch.lock");
        for _ in 0..2 {
            match std::fs::OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut f) => {
                    let _ = write!(f, "{}", std::process::id());
                    return Ok(OutLock { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let pid = std::fs::read_to_string(&path).unwrap_or_default();
                    let alive = pid
                        .trim()
                        .parse::<u32>()
                        .is_ok_and(|p| Path::new(&format!("/proc/{p}")).exists());
                    if alive {
                        return Err(BatchError::Locked {
                            out: out.to_path_buf(),
                            pid: pid.trim().to_string(),
                        });
                    }
                    let _ = std::fs::remove_file(&path);
                }
                Err(e) => return Err(PathIo::at(&path)(e).into()),
            }
        }
        Err(BatchError::LockRace { path })
    }

    /// Remove the hidden temporaries an interrupted run left in the folder (we hold the lock, so no
    /// live writer owns them).
    pub fn clean_temporaries(&self) -> usize {
        let Some(dir) = self.path.parent() else { return 0 };
        let Ok(rd) = std::fs::read_dir(dir) else { return 0 };
        let mut n = 0;
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            // Every writer's temporaries are `.NAME.PID.N.tmp` (drape_formats::atomic).
            let ours = drape_formats::atomic::temporary_owner(&name).is_some();
            if ours {
                let p = e.path();
                let ok = if p.is_dir() {
                    std::fs::remove_dir_all(&p)
                } else {
                    std::fs::remove_file(&p)
                };
                n += ok.is_ok() as usize;
            }
        }
        n
    }
}

impl Drop for OutLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const JOB: &str = r#"
out = "out"
formats = ["usdc", ".PC2"]
garments = ["t-shirt", "garments/coat.obj"]
baseline = true

[[motions]]
path = "m/walk.txt"
frames = "0..10"

[[motions]]
path = "m/spin.txt"
name = "turn"
"#;

    #[test]
    fn a_job_expands_into_items_with_resolved_paths() {
        let job = Job::parse(Path::new("/jobs/a.toml"), JOB).unwrap();
        let names: Vec<&str> = job.items().iter().map(|i| i.name.as_str()).collect();
        assert_eq!(names, ["walk_t-shirt", "walk_coat", "turn_t-shirt", "turn_coat"]);
        let i = &job.items()[1];
        assert_eq!(i.motion, Path::new("/jobs/m/walk.txt"));
        assert_eq!(i.garment, GarmentSpec::Obj("/jobs/garments/coat.obj".into()));
        assert_eq!(i.frames.resolve(100).unwrap(), 0..10);
        let outputs: Vec<(&Path, OutputKind)> = i.outputs.iter().map(|o| (o.path(), o.kind())).collect();
        assert_eq!(
            outputs,
            [
                (Path::new("/jobs/out/walk_coat.usdc"), OutputKind::Usdc),
                (Path::new("/jobs/out/walk_coat.pc2"), OutputKind::Pc2)
            ]
        );
        // The fingerprint follows the settings.
        let mut other = job.clone();
        other.config.drape.push_out_mm = 2.0;
        assert_ne!(job.fingerprint(i), other.fingerprint(i));
        assert_eq!(job.fingerprint(i), job.clone().fingerprint(i));
        // The run config's fingerprint is the one the hand-kept field list of earlier versions gave,
        // so manifests written by them still match (their items are not draped again).
        let d = &job.config.drape;
        let before = serde_json::json!({
            "drape": env!("CARGO_PKG_VERSION"), "item": i, "baseline": d.baseline, "model": d.model,
            "levels": d.levels, "with_body": d.with_body, "clip_frames": d.clip_frames,
            "push_out": d.push_out, "push_out_mm": d.push_out_mm, "betas": d.betas, "body": d.body,
            "preview_frames": d.preview_frames, "report": d.report,
        });
        assert_eq!(
            job.fingerprint(i),
            format!("{:016x}", fnv1a(before.to_string().as_bytes(), FNV_OFFSET))
        );
    }

    #[test]
    fn bad_jobs_name_the_field() {
        let bad = |text: &str, field: &str| {
            let e = Job::parse(Path::new("j.toml"), text).unwrap_err().to_string();
            assert!(e.contains("j.toml") && e.contains(field), "{e}");
        };
        bad(&JOB.replace("\"usdc\"", "\"abc\""), "formats");
        bad(&JOB.replace("\"t-shirt\", ", "\"poncho\", "), "garments");
        bad(
            &JOB.replace("baseline = true", "baseline = true\nsamples = 2"),
            "samples",
        );
        bad(&JOB.replace("name = \"turn\"", "name = \"walk\""), "motions");
        bad(&JOB.replace("baseline", "basline"), "basline");
        // Item names are file names in `out`: none may leave it or hide control characters.
        for name in ["../../x", "/tmp/x", "a\\tb", ".hidden"] {
            let e = Job::parse(
                Path::new("j.toml"),
                &JOB.replace("name = \"turn\"", &format!("name = \"{name}\"")),
            )
            .unwrap_err()
            .to_string();
            assert!(e.contains("motions") && e.contains("cannot name a file"), "{name}: {e}");
        }
    }

    #[test]
    fn a_job_takes_a_graph_file_that_owns_the_stage_settings() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(
            d.path().join("g.toml"),
            "version = 1\n[[stages]]\nkind = \"pose\"\n[[stages]]\nkind = \"skin\"\n\
             [[stages]]\nkind = \"process\"\nname = \"wind\"\ncommand = [\"wind\"]\n\
             [[stages]]\nkind = \"post\"\npush_out_mm = 2.0\n",
        )
        .unwrap();
        let job = d.path().join("j.toml");
        let with_graph = JOB.replace("baseline = true", "baseline = true\ngraph = \"g.toml\"");
        let j = Job::parse(&job, &with_graph).unwrap();
        let s = &j.config.drape;
        assert_eq!(s.push_out_mm, 2.0);
        assert!(matches!(&s.after_skin[..], [crate::graph_file::AfterSkin::Process(p), _] if p.name == "wind"));
        let plain = Job::parse(&job, JOB).unwrap();
        assert_ne!(j.fingerprint(&j.items()[0]), plain.fingerprint(&plain.items()[0]));
        let e = Job::parse(&job, &with_graph.replace("graph =", "push_out_mm = 3.0\ngraph ="))
            .unwrap_err()
            .to_string();
        assert!(e.contains("push_out_mm") && e.contains("g.toml"), "{e}");
        let e = Job::parse(&job, &with_graph.replace("g.toml", "missing.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("graph") && e.contains("missing.toml"), "{e}");
    }

    #[test]
    fn the_shipped_example_job_reads() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../samples/jobs/example.toml");
        let job = Job::read(&path).unwrap();
        assert_eq!(job.items().len(), 4, "2 motions x 2 garments");
        for item in job.items() {
            assert!(item.motion.is_file(), "{} does not exist", item.motion.display());
            assert_eq!(item.outputs.len(), 3);
        }
    }

    #[test]
    fn fnv_matches_the_published_test_vectors() {
        assert_eq!(fnv1a(b"", FNV_OFFSET), 0xcbf29ce484222325);
        assert_eq!(fnv1a(b"a", FNV_OFFSET), 0xaf63dc4c8601ec8c);
        assert_eq!(fnv1a(b"foobar", FNV_OFFSET), 0x85944171f73967e8);
    }
}
