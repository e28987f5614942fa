//! `drape stitch`: assembles an item of a farm job from its chunks, and the job's summary.
//!
//! An item is stitched only when every chunk's record is there and checks out: it is one of the item's
//! chunks (no stale chunk of another chunk size overlapping it, no record under another chunk's name),
//! it has the job's settings fingerprint, the item's frame rate and mesh topology, the same draping
//! (model or baseline) as the others, and every file it lists still has its size and hash. Then the
//! USD manifest and clip-set layers are written over the chunks, the PC2 pieces are concatenated, the
//! per-frame figures are added up (the accelerations of the chunks' edge frames were taken across the
//! boundary by their tasks, from the context frames) and the item's manifest is written last, as
//! `drape batch` writes it. Stitching a complete item again does nothing.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{ChunkRecord, FarmError, FarmJob, NotComplete, topology_signature};
use crate::batch::Manifest;
use crate::output::OutputKind;
use crate::sequence::{RunOptions, Sequence, SequenceSpec};
use crate::sinks::cache::{CacheSink, body_cache_path};
use crate::sinks::completion::CompletedSequence;
use crate::sinks::metrics::SequenceMetrics;
use drape_formats::cache::{AnimatedMeshWriter, ClipChunk, MeshFrame, Pc2Writer, UsdCacheOptions, UsdEncoding};

/// What stitching an item did.
#[derive(Clone, Debug)]
pub enum Stitched {
    /// Assembled now.
    Now(CompletedSequence),
    /// Complete from an earlier stitch (its manifest and files check out): nothing written.
    Already(Manifest),
}

/// The run options a stitch prepares an item's sequence with: the job's body, no network (the
/// stitch drapes nothing; the records say how the chunks were draped).
pub fn run_options(farm: &FarmJob) -> Result<RunOptions, FarmError> {
    let mut config = farm.job.config.clone();
    config.drape.baseline = true;
    config.drape.model = None;
    config.clean_temporaries = true;
    let prepared = config.prepare().map_err(|e| FarmError::Field {
        job: farm.job.file.clone(),
        field: e.field,
        message: e.message,
    })?;
    Ok(prepared.run)
}

/// Stitch one item (see the module docs).
pub fn stitch_item(farm: &FarmJob, item: &SequenceSpec, opts: &RunOptions) -> Result<Stitched, FarmError> {
    if let Ok(m) = farm.job.check_complete(item) {
        return Ok(Stitched::Already(m));
    }
    let fail = |message: String| FarmError::Item {
        item: item.name.clone(),
        message,
    };
    // Every chunk task has ended (the stitch step depends on them): what they left is stale.
    let seq = Sequence::prepare(0, item.clone(), None, opts).map_err(|e| fail(e.message))?;
    drape_formats::cache::remove_stale_temporaries_in(&farm.farm_dir(&item.name));
    let records = chunk_records(farm, item, &seq)?;
    let start = seq.frames.start;
    let draped_with = records[0].draped_with.clone();
    let out = &farm.job.out;
    let mut files: Vec<PathBuf> = Vec::new();
    for o in &item.outputs {
        match (o.kind(), o.kind().usd_encoding()) {
            (_, Some(encoding)) => {
                let mut chunks = Vec::new();
                for r in &records {
                    let clip = clip_path(o, encoding, r.chunk);
                    let rel = clip.strip_prefix(out).unwrap_or(&clip);
                    if !r.files.iter().any(|f| f.path == rel) {
                        return Err(chunk_error(r, format!("its task wrote no clip {}", clip.display())));
                    }
                    chunks.push(ClipChunk {
                        path: clip,
                        start: r.frames[0] as f64,
                    });
                }
                let meta = CacheSink::usd_meta(&seq, start, &draped_with);
                let opts = UsdCacheOptions {
                    encoding,
                    clip_frames: Some(farm.chunk_frames),
                };
                let written = drape_formats::cache::write_clip_set(o, &meta, opts, seq.frames.len() as u64, &chunks)
                    .map_err(|e| fail(e.to_string()))?;
                files.extend(written);
            }
            (OutputKind::Pc2, None) => {
                files.push(assemble_pc2(farm, &seq, &records, o, false)?);
                if seq.with_body {
                    files.push(assemble_pc2(farm, &seq, &records, &body_cache_path(o), true)?);
                }
            }
            _ => return Err(fail(format!("{}: not a format a farm job writes", o.display()))),
        }
    }
    let per_frame = records.iter().flat_map(|r| r.per_frame.iter().cloned()).collect();
    let pushed = records.iter().map(|r| r.pushed).sum();
    let done = CompletedSequence {
        id: 0,
        name: item.name.clone(),
        files,
        metrics: Some(SequenceMetrics::from_frames(
            per_frame,
            records[0].garment_vertices,
            pushed,
        )),
    };
    farm.job.complete_item(item, &done).map_err(|e| fail(e.to_string()))?;
    Ok(Stitched::Now(done))
}

/// `ITEM.clips/chunk_NNNNN.EXT` beside a USD output, as the piece writer names it.
fn clip_path(out: &Path, encoding: UsdEncoding, chunk: usize) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = match encoding {
        UsdEncoding::Usda => "usda",
        UsdEncoding::Usdc => "usdc",
    };
    out.with_file_name(format!("{stem}.clips/chunk_{chunk:05}.{ext}"))
}

fn chunk_error(r: &ChunkRecord, message: String) -> FarmError {
    FarmError::Chunk {
        item: r.item.clone(),
        chunk: r.chunk,
        frames: r.frames[0]..r.frames[1],
        message,
    }
}

/// The item's chunk records, one per chunk in order, each checked (module docs); the first problem
/// found is the error.
fn chunk_records(farm: &FarmJob, item: &SequenceSpec, seq: &Sequence) -> Result<Vec<ChunkRecord>, FarmError> {
    let expected = farm.chunks(&seq.frames);
    let dir = farm.farm_dir(&item.name);
    let mut found: Vec<Option<(PathBuf, ChunkRecord)>> = vec![None; expected.len()];
    let mut names: Vec<(usize, PathBuf)> = Vec::new();
    if let Ok(rd) = std::fs::read_dir(&dir) {
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let index = name
                .strip_prefix("chunk_")
                .and_then(|s| s.strip_suffix(".json"))
                .and_then(|s| s.parse::<usize>().ok());
            if let Some(i) = index {
                names.push((i, e.path()));
            }
        }
    }
    names.sort();
    let sig = topology_signature(seq);
    for (i, path) in names {
        let r: ChunkRecord = drape_sim::dataset::read_json(&path).map_err(|e| FarmError::io(&path, e))?;
        let bad = |message: String| {
            chunk_error(
                &r,
                format!("{}: {message}", path.file_name().unwrap_or_default().to_string_lossy()),
            )
        };
        if r.chunk != i {
            return Err(bad(format!(
                "a record of chunk {} under chunk {i}'s name: a duplicated chunk",
                r.chunk
            )));
        }
        let frames = r.frames[0]..r.frames[1];
        match expected.get(i) {
            Some(want) if *want == frames => {}
            Some(want) => {
                return Err(bad(format!(
                    "overlaps the item's chunk {i} (frames {}..{}) without being it: a stale chunk of another chunk size",
                    want.start, want.end
                )));
            }
            None => {
                return Err(bad(format!(
                    "the item's {} frames {}..{} have {} chunks of {}: a stale chunk",
                    seq.frames.len(),
                    seq.frames.start,
                    seq.frames.end,
                    expected.len(),
                    farm.chunk_frames
                )));
            }
        }
        if r.fps != seq.fps {
            return Err(bad(format!("frame rate {} fps, the item's is {}", r.fps, seq.fps)));
        }
        if r.topology != sig {
            return Err(bad(
                "its meshes' topology differs from the item's garment and body".into()
            ));
        }
        if r.per_frame.len() != frames.len() {
            return Err(bad(format!(
                "quality figures for {} of its {} frames",
                r.per_frame.len(),
                frames.len()
            )));
        }
        if let Some((p, first)) = found.iter().flatten().next()
            && first.draped_with != r.draped_with
        {
            return Err(bad(format!(
                "draped with the {}, {} with the {}",
                r.draped_with,
                p.display(),
                first.draped_with
            )));
        }
        farm.verify_record(item, &r).map_err(|e| bad(e.to_string()))?;
        found[i] = Some((path, r));
    }
    let missing: Vec<String> = found
        .iter()
        .enumerate()
        .filter(|(_, f)| f.is_none())
        .map(|(i, _)| format!("{i} (frames {}..{})", expected[i].start, expected[i].end))
        .collect();
    if !missing.is_empty() {
        return Err(FarmError::Item {
            item: item.name.clone(),
            message: format!(
                "{} of its {} chunks are missing: {} (run their drape tasks; nothing was stitched)",
                missing.len(),
                expected.len(),
                missing.join(", ")
            ),
        });
    }
    Ok(found.into_iter().flatten().map(|(_, r)| r).collect())
}

/// Concatenate the PC2 pieces of the garment (or the body) into the item's cache at `out`.
fn assemble_pc2(
    farm: &FarmJob,
    seq: &Sequence,
    records: &[ChunkRecord],
    out: &Path,
    body: bool,
) -> Result<PathBuf, FarmError> {
    let meta = CacheSink::pc2_meta(seq, seq.frames.start, body);
    let fail = |e: drape_formats::cache::CacheError| FarmError::Item {
        item: seq.name().into(),
        message: e.to_string(),
    };
    let mut w = Box::new(Pc2Writer::create(out, &meta).map_err(fail)?);
    for r in records {
        let name = format!("chunk_{:05}{}", r.chunk, if body { ".body.pc2" } else { ".pc2" });
        let piece = farm.farm_dir(&r.item).join(name);
        let c = drape_formats::cache::read_pc2(&piece).map_err(fail)?;
        if c.frames.len() != r.frames[1] - r.frames[0] {
            return Err(chunk_error(
                r,
                format!("{} holds {} frames", piece.display(), c.frames.len()),
            ));
        }
        for f in &c.frames {
            w.write_frame(&[MeshFrame::points(f)]).map_err(fail)?;
        }
    }
    let mut files = AnimatedMeshWriter::finish(w).map_err(fail)?;
    Ok(files.remove(0))
}

/// One item in a farm job's summary.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SummaryItem {
    pub item: String,
    /// "stitched" now, "complete" from an earlier stitch, or "incomplete: why".
    pub status: String,
    pub chunks: usize,
    pub metrics: Option<SequenceMetrics>,
}

/// `OUT/summary.json`: the job's items, their figures and what is not complete.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FarmSummary {
    pub job: PathBuf,
    pub chunk_frames: usize,
    pub items: Vec<SummaryItem>,
    pub incomplete: Vec<String>,
}

impl FarmJob {
    pub fn summary_path(&self) -> PathBuf {
        self.job.out.join("summary.json")
    }

    /// The job's summary: the items stitched now, and for the others their manifest (its fingerprint
    /// the job's and its files there at their recorded sizes: the stitch that wrote it hashed them).
    pub fn summary(&self, now: &[CompletedSequence]) -> FarmSummary {
        let mut items = Vec::new();
        let mut incomplete = Vec::new();
        for item in self.job.items() {
            let chunks = self.item_frames(item).map_or(0, |r| self.chunks(&r).len());
            let (status, metrics) = if let Some(c) = now.iter().find(|c| c.name == item.name) {
                ("stitched".to_string(), c.metrics.clone())
            } else {
                match self.manifest_unchanged(item) {
                    Ok(m) => ("complete".to_string(), m.metrics),
                    Err(why) => {
                        incomplete.push(item.name.clone());
                        (format!("incomplete: {why}"), None)
                    }
                }
            };
            items.push(SummaryItem {
                item: item.name.clone(),
                status,
                chunks,
                metrics,
            });
        }
        FarmSummary {
            job: self.job.file.clone(),
            chunk_frames: self.chunk_frames,
            items,
            incomplete,
        }
    }

    fn manifest_unchanged(&self, item: &SequenceSpec) -> Result<Manifest, NotComplete> {
        let path = self.job.manifest_path(item);
        let m: Manifest = drape_sim::dataset::read_json(&path).map_err(|_| NotComplete::NotStitched)?;
        if m.fingerprint != self.job.fingerprint(item) {
            return Err(NotComplete::StitchedWithOtherSettings);
        }
        for f in &m.files {
            let len = std::fs::metadata(&f.path).map(|m| m.len());
            if len.as_ref().ok() != Some(&f.bytes) {
                return Err(NotComplete::ChangedSinceStitched(f.path.clone()));
            }
        }
        Ok(m)
    }
}
