//! Render-farm cache generation: a `drape batch` job split into tasks a farm scheduler spreads over
//! machines, retries one by one and follows with a stitch step (`drape farm openjd`, `drape chunk`,
//! `drape stitch`).
//!
//! A task drapes one item's frames `A..B` — a chunk of `chunk_frames` frames counted from the item's
//! first — and writes:
//! ```text
//! OUT/ITEM.clips/chunk_NNNNN.usdc   the USD value clip of those frames, under the name and with the bytes
//!                                   a single run with clip_frames = chunk_frames writes
//! OUT/ITEM.farm/chunk_NNNNN.pc2     PC2 pieces (and .body.pc2), frames A..B
//! OUT/ITEM.farm/chunk_NNNNN.json    the chunk's record, written last: settings fingerprint, frame rate,
//!                                   topology, every file's size and hash, the per-frame quality figures
//! ```
//! Chunks are independent and deterministic: the latents are drawn once per sequence from its seed
//! (`SequenceModel::prepare`), never per frame or from the chunk's start, and every stage is a function
//! of the frame alone, so frames `A..B` of a chunk are those of a whole run. The two neighbours of the
//! chunk stream too (never written): the velocities (central differences) and the jitter (second
//! differences) of the chunk's first and last frames need them.
//!
//! The stitch ([`stitch`]) checks an item's records against the job and each other (missing,
//! duplicated, overlapping, other settings, frame rate or topology), writes the USD manifest and
//! clip-set layers, assembles the PC2 pieces, adds up the per-frame figures into the item's metrics and
//! writes the item's manifest `ITEM.done.json`, the same one `drape batch` writes: a farm job's output
//! folder is a complete batch (a `drape batch` of the job with `clip_frames = chunk_frames` skips it).
//!
//! Every file appears under its final name only when complete (temporary, fsync, rename); a task that
//! is killed leaves at most hidden temporaries and no record, a re-run replaces only its own chunk, and
//! a re-run of a task whose record and files check out does nothing.

pub mod openjd;
pub mod simulate;
pub mod stitch;
pub mod yaml;

use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::batch::{FileRecord, Job, JobError, fnv1a, record};
use crate::error::PathIo;
use crate::output::OutputKind;
use crate::sequence::{Sequence, SequenceSpec};
use crate::sinks::completion::CompletedSequence;
use crate::sinks::metrics::FrameQuality;

/// The output formats a farm job writes: those that can be assembled from chunks. A glTF animation is
/// one buffer and a preview sheet samples the whole shot; an OBJ folder is renamed into place whole.
pub const FARM_FORMATS: [OutputKind; 4] = [OutputKind::Usdc, OutputKind::Usda, OutputKind::Usd, OutputKind::Pc2];

/// Frames per chunk when neither `--chunk-frames` nor the job's `clip_frames` says.
pub const DEFAULT_CHUNK_FRAMES: usize = 100;

/// Why a farm job, task or stitch cannot go on; names the job file, item, chunk and field.
#[derive(Debug, thiserror::Error)]
pub enum FarmError {
    #[error(transparent)]
    Job(#[from] JobError),
    #[error("{job}: {field}: {message}")]
    Field {
        job: PathBuf,
        field: &'static str,
        message: String,
    },
    #[error("{item}: {message}")]
    Item { item: String, message: String },
    #[error("{item}: chunk {chunk} (frames {}..{}): {message}", frames.start, frames.end)]
    Chunk {
        item: String,
        chunk: usize,
        frames: Range<usize>,
        message: String,
    },
    #[error("{}: {message}", path.display())]
    Io { path: PathBuf, message: String },
}

/// Why a chunk (or a stitched item) is not complete from an earlier run, or its record could not be
/// written: shown after the chunk's name ("draping (...)", "incomplete: ...").
#[derive(Debug, thiserror::Error)]
pub enum NotComplete {
    /// No record, one that does not read (the chunk never finished), or one that could not be written.
    #[error(transparent)]
    Record(#[from] drape_sim::dataset::DatasetError),
    #[error("it is a chunk of `{0}`")]
    OtherItem(String),
    #[error("it was draped with other settings (its settings fingerprint differs from the job's)")]
    OtherSettings,
    #[error("{}: records chunk {chunk} frames {}..{}", path.display(), frames[0], frames[1])]
    OtherWindow {
        path: PathBuf,
        chunk: usize,
        frames: [usize; 2],
    },
    #[error(transparent)]
    Unreadable(#[from] crate::error::PathIo),
    #[error("{} changed since its task wrote it (or a re-run was cut short)", .0.display())]
    Changed(PathBuf),
    #[error("the metrics cover {got} frames of the chunk's {want}")]
    Metrics { got: usize, want: usize },
    #[error("not stitched")]
    NotStitched,
    #[error("stitched with other settings")]
    StitchedWithOtherSettings,
    #[error("{} changed since it was stitched", .0.display())]
    ChangedSinceStitched(PathBuf),
}

impl FarmError {
    pub(crate) fn io(path: &Path, e: impl std::fmt::Display) -> FarmError {
        FarmError::Io {
            path: path.into(),
            message: e.to_string(),
        }
    }
}

/// A batch job as a farm runs it: its USD value clips are the chunks.
#[derive(Clone, Debug)]
pub struct FarmJob {
    pub job: Job,
    pub chunk_frames: usize,
}

/// One task of the drape step: an item's chunk.
#[derive(Clone, Debug, PartialEq)]
pub struct ChunkTask {
    pub item: SequenceSpec,
    /// Index of the chunk in the item (its USD clip number).
    pub chunk: usize,
    /// The motion frames it writes.
    pub frames: Range<usize>,
    /// The item's whole range.
    pub item_frames: Range<usize>,
}

/// A chunk's record: what its task wrote and measured, checked by the stitch and by a re-run.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ChunkRecord {
    pub item: String,
    /// The item's settings fingerprint (`Job::fingerprint`, with `clip_frames = chunk_frames`).
    pub fingerprint: String,
    pub chunk: usize,
    /// `[A, B)` motion frames.
    pub frames: [usize; 2],
    pub fps: f64,
    /// [`topology_signature`] of the meshes.
    pub topology: String,
    /// "model" or "baseline" (the caches' provenance).
    pub draped_with: String,
    /// Every file the task wrote, paths relative to the output folder, in sink order.
    pub files: Vec<FileRecord>,
    pub garment_vertices: usize,
    /// Garment vertices the push-out moved in these frames.
    pub pushed: u64,
    /// The quality figures of frames A..B (accelerations from the context frames at the edges).
    pub per_frame: Vec<FrameQuality>,
}

impl FarmJob {
    /// The job at `path`, its output folder `out` if given (a wrangler's override), chunks of
    /// `chunk_frames` (default: the job's `clip_frames`, else [`DEFAULT_CHUNK_FRAMES`]).
    pub fn read(path: &Path, out: Option<&Path>, chunk_frames: Option<usize>) -> Result<FarmJob, FarmError> {
        let mut job = Job::read(path)?;
        if let Some(out) = out {
            job = job.with_out(out);
        }
        let field = |field, message: String| FarmError::Field {
            job: path.into(),
            field,
            message,
        };
        let chunk_frames = chunk_frames
            .or(job.config.drape.clip_frames)
            .unwrap_or(DEFAULT_CHUNK_FRAMES);
        if chunk_frames == 0 {
            return Err(field("chunk_frames", "must be at least 1".into()));
        }
        for f in &job.formats {
            if !FARM_FORMATS.contains(f) {
                return Err(field(
                    "formats",
                    format!(
                        "`{f}` cannot be assembled from chunks (a farm job writes {}); drape it with `drape batch`",
                        OutputKind::list(&FARM_FORMATS)
                    ),
                ));
            }
        }
        if !job.config.drape.baseline && job.config.drape.model.is_none() {
            return Err(field(
                "model",
                format!(
                    "a farm job names its model (`model = \"DIR\"`, relative to the job file) or says `baseline = true`: \
                     the workers' working folder is not yours, so the shipped weights in {}/ would not be found there \
                     and some chunks could drape as the baseline",
                    crate::pyramids::DEFAULT_MODEL_DIR
                ),
            ));
        }
        // The chunks are the value clips, so the clip size is part of what the item's files are.
        job.config.drape.clip_frames = Some(chunk_frames);
        Ok(FarmJob { job, chunk_frames })
    }

    pub fn item(&self, name: &str) -> Result<&SequenceSpec, FarmError> {
        self.job.items().iter().find(|i| i.name == name).ok_or_else(|| {
            let names: Vec<&str> = self.job.items().iter().map(|i| i.name.as_str()).collect();
            FarmError::Field {
                job: self.job.file.clone(),
                field: "item",
                message: format!("no item `{name}` in the job (its items: {})", names.join(", ")),
            }
        })
    }

    /// The item's motion frames (the motion read, at its rate change if any).
    pub fn item_frames(&self, item: &SequenceSpec) -> Result<Range<usize>, FarmError> {
        let fail = |message: String| FarmError::Item {
            item: item.name.clone(),
            message,
        };
        let motion = drape_formats::motion::read_motion(&item.motion).map_err(|e| fail(e.to_string()))?;
        let motion = match &item.rate {
            Some(r) => r.apply(motion),
            None => motion,
        };
        item.frames
            .resolve(motion.frames())
            .map_err(|m| fail(format!("{}: {m}", item.motion.display())))
    }

    /// The chunks of frames `range`: `chunk_frames` each from its start, the last one shorter.
    pub fn chunks(&self, range: &Range<usize>) -> Vec<Range<usize>> {
        (range.start..range.end)
            .step_by(self.chunk_frames)
            .map(|a| a..(a + self.chunk_frames).min(range.end))
            .collect()
    }

    /// The task of `item` that writes `frames`, which must be one of its chunks.
    pub fn task(&self, item: &SequenceSpec, frames: Range<usize>) -> Result<ChunkTask, FarmError> {
        let item_frames = self.item_frames(item)?;
        let chunks = self.chunks(&item_frames);
        let Some(chunk) = chunks.iter().position(|c| *c == frames) else {
            let list: Vec<String> = chunks
                .iter()
                .take(4)
                .map(|c| format!("{}..{}", c.start, c.end))
                .collect();
            return Err(FarmError::Item {
                item: item.name.clone(),
                message: format!(
                    "--frames {}..{} is not one of its chunks of {} frames over {}..{} ({}{})",
                    frames.start,
                    frames.end,
                    self.chunk_frames,
                    item_frames.start,
                    item_frames.end,
                    list.join(", "),
                    if chunks.len() > 4 { ", ..." } else { "" }
                ),
            });
        };
        Ok(ChunkTask {
            item: item.clone(),
            chunk,
            frames,
            item_frames,
        })
    }

    /// `OUT/ITEM.farm/`: the item's chunk records and PC2 pieces.
    pub fn farm_dir(&self, item: &str) -> PathBuf {
        self.job.out.join(format!("{item}.farm"))
    }

    pub fn record_path(&self, item: &str, chunk: usize) -> PathBuf {
        self.farm_dir(item).join(format!("chunk_{chunk:05}.json"))
    }

    /// The sequence a chunk task streams: its frames and a context frame on each side where the item
    /// has one; USD outputs as the item's (the piece writer puts the clip in `ITEM.clips/`), PC2 as
    /// pieces in `ITEM.farm/`.
    pub fn chunk_spec(&self, t: &ChunkTask) -> SequenceSpec {
        let start = if t.frames.start > t.item_frames.start {
            t.frames.start - 1
        } else {
            t.frames.start
        };
        let end = if t.frames.end < t.item_frames.end {
            t.frames.end + 1
        } else {
            t.frames.end
        };
        let outputs = t
            .item
            .outputs
            .iter()
            .map(|o| match o.kind() {
                OutputKind::Pc2 => o.with_path(self.farm_dir(&t.item.name).join(format!("chunk_{:05}.pc2", t.chunk))),
                _ => o.clone(),
            })
            .collect();
        SequenceSpec {
            frames: crate::sequence::FrameRange {
                start: Some(start),
                end: Some(end),
            },
            outputs,
            ..t.item.clone()
        }
    }

    /// Is the chunk complete from an earlier run: its record matches this job and every file it lists
    /// still has its size and hash? Returns the record, or why not.
    pub fn check_chunk(&self, t: &ChunkTask) -> Result<ChunkRecord, NotComplete> {
        let path = self.record_path(&t.item.name, t.chunk);
        let r: ChunkRecord = drape_sim::dataset::read_json(&path)?;
        self.verify_record(&t.item, &r)?;
        if r.chunk != t.chunk || r.frames != [t.frames.start, t.frames.end] {
            return Err(NotComplete::OtherWindow {
                path,
                chunk: r.chunk,
                frames: r.frames,
            });
        }
        Ok(r)
    }

    /// A record's fingerprint against the job's, and its files against the disk.
    pub(crate) fn verify_record(&self, item: &SequenceSpec, r: &ChunkRecord) -> Result<(), NotComplete> {
        if r.item != item.name {
            return Err(NotComplete::OtherItem(r.item.clone()));
        }
        if r.fingerprint != self.job.fingerprint(item) {
            return Err(NotComplete::OtherSettings);
        }
        for f in &r.files {
            let path = self.job.out.join(&f.path);
            let now = record(&path).map_err(PathIo::at(&path))?;
            if (now.bytes, &now.fnv1a64) != (f.bytes, &f.fnv1a64) {
                return Err(NotComplete::Changed(path));
            }
        }
        Ok(())
    }

    /// Write the record of a chunk whose files are all final (atomically; last, so a record means a
    /// complete chunk).
    pub fn write_record(
        &self,
        t: &ChunkTask,
        seq: &Sequence,
        done: &CompletedSequence,
    ) -> Result<ChunkRecord, NotComplete> {
        let mut files = Vec::new();
        for f in &done.files {
            let mut r = record(f).map_err(PathIo::at(f))?;
            r.path = f
                .strip_prefix(&self.job.out)
                .map_or_else(|_| f.clone(), Path::to_path_buf);
            files.push(r);
        }
        let metrics = done.metrics.clone().unwrap_or_default();
        let rec = ChunkRecord {
            item: t.item.name.clone(),
            fingerprint: self.job.fingerprint(&t.item),
            chunk: t.chunk,
            frames: [t.frames.start, t.frames.end],
            fps: seq.fps,
            topology: topology_signature(seq),
            draped_with: if seq.model.is_some() { "model" } else { "baseline" }.into(),
            files,
            garment_vertices: metrics.garment_vertices,
            pushed: metrics.pushed,
            per_frame: metrics.per_frame,
        };
        if rec.per_frame.len() != t.frames.len() {
            return Err(NotComplete::Metrics {
                got: rec.per_frame.len(),
                want: t.frames.len(),
            });
        }
        let path = self.record_path(&t.item.name, t.chunk);
        drape_sim::dataset::write_json_atomic(&path, &rec)?;
        Ok(rec)
    }
}

impl Job {
    /// The job with its outputs in `out` instead of the job file's `out` (a submit-time override).
    pub fn with_out(mut self, out: &Path) -> Job {
        for item in &mut self.config.sequences {
            item.outputs = item
                .outputs
                .iter()
                .map(|o| o.with_path(out.join(format!("{}.{}", item.name, o.kind()))))
                .collect();
        }
        self.out = out.to_path_buf();
        self
    }
}

/// What the stitch requires of every chunk of an item alike: the meshes' vertex counts and faces (and
/// whether the body is one of them), as a hash.
pub fn topology_signature(seq: &Sequence) -> String {
    let mut h = crate::batch::FNV_OFFSET;
    let mut add = |n: usize, faces: &[[u32; 3]]| {
        h = fnv1a(&(n as u64).to_le_bytes(), h);
        for f in faces {
            for v in f {
                h = fnv1a(&v.to_le_bytes(), h);
            }
        }
    };
    add(seq.garment.num_vertices(), &seq.garment.faces);
    if seq.with_body {
        add(seq.assets.model.num_vertices(), &seq.assets.model.faces);
    }
    format!("{h:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    const JOB: &str = r#"
out = "out"
formats = ["usdc", "pc2"]
garments = ["t-shirt"]
baseline = true

[[motions]]
path = "m/walk.txt"
frames = "3..20"
"#;

    fn farm(text: &str) -> FarmJob {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("j.toml");
        std::fs::write(&p, text).unwrap();
        FarmJob::read(&p, Some(Path::new("/farm/out")), Some(8)).unwrap()
    }

    #[test]
    fn chunks_tile_the_range_from_its_start() {
        let f = farm(JOB);
        assert_eq!(f.chunks(&(3..20)), [3..11, 11..19, 19..20]);
        assert_eq!(f.chunks(&(0..8)).len(), 1);
        assert_eq!(f.chunks(&(0..8))[0], 0..8);
        assert_eq!(f.job.config.drape.clip_frames, Some(8), "the chunks are the clips");
        assert_eq!(
            f.job.items()[0].outputs[1].path(),
            Path::new("/farm/out/walk_t-shirt.pc2")
        );
        assert_eq!(
            f.record_path("walk_t-shirt", 2),
            Path::new("/farm/out/walk_t-shirt.farm/chunk_00002.json")
        );
    }

    #[test]
    fn the_context_frames_surround_the_chunk_within_the_item() {
        let f = farm(JOB);
        let t = |chunk, frames: Range<usize>| ChunkTask {
            item: f.job.items()[0].clone(),
            chunk,
            frames,
            item_frames: 3..20,
        };
        let range = |s: SequenceSpec| s.frames.resolve(100).unwrap();
        assert_eq!(range(f.chunk_spec(&t(0, 3..11))), 3..12);
        assert_eq!(range(f.chunk_spec(&t(1, 11..19))), 10..20);
        assert_eq!(range(f.chunk_spec(&t(2, 19..20))), 18..20);
        let outs = f.chunk_spec(&t(1, 11..19)).outputs;
        assert_eq!(outs[0].path(), Path::new("/farm/out/walk_t-shirt.usdc"));
        assert_eq!(outs[1].path(), Path::new("/farm/out/walk_t-shirt.farm/chunk_00001.pc2"));
    }

    #[test]
    fn the_shipped_farm_jobs_read() {
        let jobs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../samples/jobs");
        let f = FarmJob::read(&jobs.join("farm.toml"), None, None).unwrap();
        assert_eq!((f.chunk_frames, f.job.items().len()), (30, 4));
        let walk = f.item("humanoid3d_walk_t-shirt").unwrap();
        assert_eq!(f.item_frames(walk).unwrap(), 0..39);
        assert_eq!(f.chunks(&(0..39)), [0..30, 30..39]);
        let s = simulate::SimulateJobFile::read(&jobs.join("simulate.toml")).unwrap();
        assert!(simulate::is_simulate_job(&jobs.join("simulate.toml")).unwrap());
        assert!(!simulate::is_simulate_job(&jobs.join("farm.toml")).unwrap());
        assert_eq!(s.items.len(), 2);
        assert!(s.items.contains(&"humanoid3d_walk__shorts__cotton".to_string()));
    }

    #[test]
    fn formats_that_cannot_be_assembled_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("j.toml");
        std::fs::write(&p, JOB.replace("\"pc2\"", "\"glb\"")).unwrap();
        let e = FarmJob::read(&p, None, None).unwrap_err().to_string();
        assert!(
            e.contains("j.toml") && e.contains("formats") && e.contains("glb"),
            "{e}"
        );
        std::fs::write(&p, JOB).unwrap();
        let e = FarmJob::read(&p, None, Some(0)).unwrap_err().to_string();
        assert!(e.contains("chunk_frames"), "{e}");
        std::fs::write(&p, JOB.replace("baseline = true", "")).unwrap();
        let e = FarmJob::read(&p, None, None).unwrap_err().to_string();
        assert!(e.contains("model") && e.contains("samples/models/trained"), "{e}");
        std::fs::write(&p, JOB).unwrap();
        assert_eq!(
            FarmJob::read(&p, None, None).unwrap().chunk_frames,
            DEFAULT_CHUNK_FRAMES
        );
    }
}
