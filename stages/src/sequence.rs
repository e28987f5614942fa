//! One sequence of a job (a motion × a garment × a seed), prepared once before its frames stream: the
//! motion read and retargeted, the garment put on the body, the outputs named, and in model mode the
//! per-sequence condition images and latents. Shared by every frame of the sequence through an `Arc`.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use drape_body::garment::mesh::CornerUv;
use drape_body::garment::{Garment, SkinBinding, TopologyKind};
use drape_body::retarget::Retargeter;
use drape_formats::motion::{Motion, read_motion};
use serde::{Deserialize, Serialize};

use crate::garment::{BodyAssets, GarmentSpec, LoadedGarment, TopologyAtlas};
use crate::output::Output;
use crate::pyramids::{ModelSet, SequenceModel};

/// A frame range `A..B` (end exclusive; either side may be left out).
/// What is wrong with a sequence's frames, frame rate or outputs (checked before any work).
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("frames `{text}`: expected A..B (end exclusive)")]
    RangeSyntax { text: String },
    #[error("frames `{text}`: bad {what} `{value}`")]
    RangeBound {
        text: String,
        what: &'static str,
        value: String,
    },
    #[error("frames {start}..{end} is empty or outside the motion's {frames} frames")]
    RangeOutside { start: usize, end: usize, frames: usize },
    #[error("frame rate {fps} is not in (0, 1000] frames per second")]
    Rate { fps: f64 },
    #[error("output {} is given twice", path.display())]
    OutputTwice { path: PathBuf },
    #[error("outputs {} and {} both write {}", first.display(), second.display(), file.display())]
    OutputsCollide {
        first: PathBuf,
        second: PathBuf,
        file: PathBuf,
    },
    #[error("output {}: cannot create its folder: {source}", path.display())]
    OutputFolder {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("output {}: is a folder", path.display())]
    OutputIsFolder { path: PathBuf },
    #[error(transparent)]
    Place(#[from] crate::output::OutputPlaceError),
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct FrameRange {
    pub start: Option<usize>,
    pub end: Option<usize>,
}

impl FrameRange {
    pub fn parse(s: &str) -> Result<FrameRange, SpecError> {
        let (a, b) = s
            .split_once("..")
            .ok_or_else(|| SpecError::RangeSyntax { text: s.to_string() })?;
        let num = |x: &str, what: &'static str| -> Result<Option<usize>, SpecError> {
            if x.trim().is_empty() {
                Ok(None)
            } else {
                x.trim().parse().map(Some).map_err(|_| SpecError::RangeBound {
                    text: s.to_string(),
                    what,
                    value: x.to_string(),
                })
            }
        };
        Ok(FrameRange {
            start: num(a, "start")?,
            end: num(b, "end")?,
        })
    }

    /// The range within a motion of `frames` frames, or why it is empty or outside.
    pub fn resolve(&self, frames: usize) -> Result<Range<usize>, SpecError> {
        let (a, b) = (self.start.unwrap_or(0), self.end.unwrap_or(frames));
        if a >= b || b > frames {
            return Err(SpecError::RangeOutside {
                start: a,
                end: b,
                frames,
            });
        }
        Ok(a..b)
    }
}

impl TryFrom<String> for FrameRange {
    type Error = SpecError;
    fn try_from(s: String) -> Result<Self, SpecError> {
        FrameRange::parse(&s)
    }
}

impl From<FrameRange> for String {
    fn from(r: FrameRange) -> String {
        let f = |x: Option<usize>| x.map(|v| v.to_string()).unwrap_or_default();
        format!("{}..{}", f(r.start), f(r.end))
    }
}

/// What a sequence is, before anything is read.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SequenceSpec {
    /// Names the sequence in messages and reports (`walk_t-shirt_s1`).
    pub name: String,
    pub motion: PathBuf,
    #[serde(with = "garment_spec_serde")]
    pub garment: GarmentSpec,
    #[serde(default)]
    pub frames: FrameRange,
    /// Seed of the latents (fixed over the whole sequence, so frames do not flicker).
    pub seed: u64,
    /// Output files, each of the kind its extension names.
    pub outputs: Vec<Output>,
    /// Another frame rate for the caches than the motion's (absent: the motion's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate: Option<RateChange>,
}

/// A new frame rate: the motion resampled to it over the same time span, or (`retime`) its frames
/// kept and played at it (faster or slower).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RateChange {
    /// Frames per second, > 0.
    pub fps: f64,
    #[serde(default)]
    pub retime: bool,
}

impl RateChange {
    pub fn check(&self) -> Result<(), SpecError> {
        if self.fps.is_finite() && self.fps > 0.0 && self.fps <= 1000.0 {
            Ok(())
        } else {
            Err(SpecError::Rate { fps: self.fps })
        }
    }

    /// The motion at this rate.
    pub fn apply(&self, mut m: Motion) -> Motion {
        if self.retime {
            m.fps = self.fps as f32;
            m
        } else {
            drape_formats::motion::resample(&m, self.fps)
        }
    }
}

mod garment_spec_serde {
    use super::GarmentSpec;
    use serde::{Deserialize, Deserializer, Serializer};

    pub(super) fn serialize<S: Serializer>(g: &GarmentSpec, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&g.to_string())
    }
    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<GarmentSpec, D::Error> {
        let s = String::deserialize(d)?;
        GarmentSpec::parse(&s).map_err(serde::de::Error::custom)
    }
}

/// Why a sequence could not be prepared: names the sequence and the file at fault.
#[derive(Debug, thiserror::Error)]
#[error("{sequence}: {message}")]
pub struct SequenceError {
    pub sequence: String,
    pub message: String,
}

/// A sequence ready to stream.
pub struct Sequence {
    /// Position in the run (the pipeline's sequence id).
    pub id: u64,
    pub spec: SequenceSpec,
    pub motion: Motion,
    pub retargeter: Retargeter,
    pub frames: Range<usize>,
    pub fps: f64,
    pub assets: Arc<BodyAssets>,
    pub garment: Garment,
    pub topology: Arc<TopologyAtlas>,
    /// The garment vertices' skinning binding (a subset of the topology's).
    pub binding: SkinBinding,
    /// Body shape (empty: the mean shape).
    pub betas: Vec<f32>,
    /// Mean and max registration error (m) when the garment was a raw OBJ registered on load.
    pub registration: Option<(f32, f32)>,
    /// The garment's texture coordinates per face corner, for the caches.
    pub garment_uv: Option<CornerUv>,
    /// Model mode: the per-sequence condition images and latents; `None` in baseline mode.
    pub model: Option<SequenceModel>,
    /// Add the posed body to the caches as a second mesh.
    pub with_body: bool,
}

/// Options shared by every sequence of a run.
#[derive(Clone)]
pub struct RunOptions {
    pub assets: Arc<BodyAssets>,
    pub betas: Vec<f32>,
    /// `None`: baseline (the template skinned, no network).
    pub model: Option<Arc<ModelSet>>,
    /// Stop after this many pyramid levels (detail control); `None`: all.
    pub levels: Option<usize>,
    pub with_body: bool,
    /// Remove what killed runs left beside the outputs (temporaries of processes no longer alive).
    /// Off for a farm chunk: other hosts' live writers share the folder and `/proc` knows nothing of
    /// them; the stitch, which runs when every chunk task has ended, cleans instead.
    pub clean_temporaries: bool,
}

impl Sequence {
    /// Read and check everything the sequence needs, so that a bad input fails here, before any frame
    /// reaches a sink (and, in a batch, fails only its own item).
    /// `motion`: the motion if already read from `spec.motion`.
    pub fn prepare(
        id: u64,
        spec: SequenceSpec,
        motion: Option<Motion>,
        opts: &RunOptions,
    ) -> Result<Sequence, SequenceError> {
        let fail = |message: String| SequenceError {
            sequence: spec.name.clone(),
            message,
        };
        let motion = match motion {
            Some(m) => m,
            None => read_motion(&spec.motion).map_err(|e| fail(e.to_string()))?,
        };
        // `frames` counts frames at the new rate.
        let motion = match &spec.rate {
            Some(r) => {
                r.check().map_err(|e| fail(format!("{}: {e}", spec.motion.display())))?;
                r.apply(motion)
            }
            None => motion,
        };
        let frames = spec
            .frames
            .resolve(motion.frames())
            .map_err(|m| fail(format!("{}: {m}", spec.motion.display())))?;
        for f in frames.clone() {
            let t = motion.root_translation[f];
            if !t.is_finite() {
                return Err(fail(format!(
                    "{}: frame {f}: root translation is not finite ({t})",
                    spec.motion.display()
                )));
            }
        }
        let model = &opts.assets.model;
        let retargeter = Retargeter::new(model, &opts.betas, &motion)
            .map_err(|e| fail(format!("{}: {e}", spec.motion.display())))?;
        // Every pose of the range, so a broken frame fails the sequence here rather than mid-stream.
        for f in frames.clone() {
            let pose = retargeter.pose(&motion, f);
            if let Some(j) = pose.rotations.iter().position(|q| !q.is_finite()) {
                return Err(fail(format!(
                    "{}: frame {f}: joint {j} rotation is not finite",
                    spec.motion.display()
                )));
            }
        }
        let LoadedGarment {
            garment,
            topology,
            registration,
            uv: garment_uv,
        } = opts.assets.garment(&spec.garment).map_err(|e| fail(e.to_string()))?;
        // The files read: no output may replace them.
        let mut inputs: Vec<PathBuf> = vec![spec.motion.clone()];
        if let crate::garment::GarmentSpec::Obj(obj) = &spec.garment {
            inputs.push(obj.clone());
            inputs.push(drape_body::garment::file::mask_path(obj));
        }
        let inputs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
        for out in &spec.outputs {
            check_output(out, opts.with_body, &inputs).map_err(|e| fail(e.to_string()))?;
        }
        check_distinct(&spec.outputs, opts.with_body).map_err(|e| fail(e.to_string()))?;
        // What a killed run of these outputs left behind goes now (a USD's value clips included).
        for out in spec.outputs.iter().filter(|_| opts.clean_temporaries) {
            for p in out.written_paths(opts.with_body) {
                drape_formats::cache::remove_stale_temporaries(&p);
                drape_formats::cache::remove_stale_temporaries_in(&p.with_extension("clips"));
            }
        }
        let binding = topology.topology.binding.subset(&garment.vertices);
        let seq_model = match &opts.model {
            None => None,
            Some(set) if set.shipped_skips(&garment).is_some() => None,
            Some(set) => Some(
                SequenceModel::prepare(set, &opts.assets, &topology, &garment, spec.seed, opts.levels)
                    .map_err(|e| fail(e.to_string()))?,
            ),
        };
        Ok(Sequence {
            id,
            fps: drape_formats::motion::standard_rate(motion.fps as f64),
            motion,
            retargeter,
            frames,
            assets: opts.assets.clone(),
            garment,
            topology,
            binding,
            betas: opts.betas.clone(),
            registration,
            garment_uv,
            model: seq_model,
            with_body: opts.with_body,
            spec,
        })
    }

    pub fn name(&self) -> &str {
        &self.spec.name
    }

    pub fn topology_kind(&self) -> TopologyKind {
        self.topology.topology.kind
    }
}

/// No two outputs may write one file (`--out a.pc2 --out a.body.pc2 --with-body` would lose a cache).
fn check_distinct(outputs: &[Output], with_body: bool) -> Result<(), SpecError> {
    let mut seen: Vec<(PathBuf, &Path)> = Vec::new();
    for out in outputs {
        for p in out.written_paths(with_body) {
            // Compared as absolute paths, so `a.pc2` and `./a.pc2` are one file.
            let key = std::path::absolute(&p).unwrap_or_else(|_| p.clone());
            if let Some((_, other)) = seen.iter().find(|(k, _)| *k == key) {
                return Err(if *other == out.path() {
                    SpecError::OutputTwice {
                        path: out.path().to_path_buf(),
                    }
                } else {
                    SpecError::OutputsCollide {
                        first: other.to_path_buf(),
                        second: out.path().to_path_buf(),
                        file: p.clone(),
                    }
                });
            }
            seen.push((key, out.path()));
        }
    }
    Ok(())
}

/// An output needs a folder it can be written in (made if missing), and must not replace an input or
/// a folder of other files; its kind was checked when it was named.
fn check_output(out: &Output, with_body: bool, inputs: &[&Path]) -> Result<(), SpecError> {
    let path = out.path();
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(|source| SpecError::OutputFolder {
        path: path.to_path_buf(),
        source,
    })?;
    if path.is_dir() {
        return Err(SpecError::OutputIsFolder {
            path: path.to_path_buf(),
        });
    }
    out.check_place(with_body, inputs)?;
    Ok(())
}

#[cfg(test)]
mod distinct_tests {
    use super::*;

    #[test]
    fn outputs_that_write_one_file_are_refused() {
        let p = |s: &str| Output::new(s).unwrap();
        assert!(check_distinct(&[p("a.pc2"), p("a.usdc"), p("a.glb")], true).is_ok());
        let e = check_distinct(&[p("a.pc2"), p("a.body.pc2")], true)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("a.pc2") && e.contains("a.body.pc2") && e.contains("both write"),
            "{e}"
        );
        // Without the body the same pair is two files.
        assert!(check_distinct(&[p("a.pc2"), p("a.body.pc2")], false).is_ok());
        assert!(check_distinct(&[p("x/a.usdc"), p("x/./a.usdc")], false).is_err());
        assert!(
            check_distinct(&[p("a.usdc"), p("a.usdc")], false)
                .unwrap_err()
                .to_string()
                .contains("given twice")
        );
        // An OBJ output is a folder `a/`.
        assert!(check_distinct(&[p("a.obj"), p("a.OBJ")], false).is_err());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_ranges_parse_resolve_and_round_trip() {
        let r = FrameRange::parse("10..20").unwrap();
        assert_eq!(r.resolve(30).unwrap(), 10..20);
        assert_eq!(FrameRange::parse("..5").unwrap().resolve(30).unwrap(), 0..5);
        assert_eq!(FrameRange::parse("25..").unwrap().resolve(30).unwrap(), 25..30);
        assert!(FrameRange::parse("5..5").unwrap().resolve(30).is_err());
        assert!(FrameRange::parse("0..31").unwrap().resolve(30).is_err());
        assert!(FrameRange::parse("7").is_err());
        assert!(FrameRange::parse("a..3").is_err());
        assert_eq!(String::from(r), "10..20");
        assert_eq!(String::from(FrameRange::default()), "..");
    }

    #[test]
    fn an_output_that_is_a_folder_is_refused() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir(d.path().join("x.usdc")).unwrap();
        let e = check_output(&Output::new(d.path().join("x.usdc")).unwrap(), false, &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.usdc") && e.contains("is a folder"), "{e}");
        assert!(check_output(&Output::new(d.path().join("new/y.usdc")).unwrap(), false, &[]).is_ok());
        assert!(d.path().join("new").is_dir(), "its folder is made");
    }

    /// An output that is an input (by another spelling, or through a symlink) is refused; so is an
    /// OBJ sequence whose folder holds an input; a body cache beside a PC2 counts as written.
    #[test]
    fn an_output_that_would_replace_an_input_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path();
        std::fs::write(p.join("walk.glb"), "motion").unwrap();
        std::fs::create_dir(p.join("g")).unwrap();
        std::fs::write(p.join("g/shorts.obj"), "garment").unwrap();
        std::fs::write(p.join("a.body.pc2"), "a body cache").unwrap();
        std::os::unix::fs::symlink(p.join("walk.glb"), p.join("link.glb")).unwrap();
        let inputs = [p.join("walk.glb"), p.join("g/shorts.obj"), p.join("a.body.pc2")];
        let inputs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
        let refused = |out: &str, body: bool| {
            check_output(&Output::new(p.join(out)).unwrap(), body, &inputs)
                .err()
                .map(|e| e.to_string())
        };
        for out in ["walk.glb", "./walk.glb", "link.glb", "g.obj"] {
            let e = refused(out, false).unwrap_or_else(|| panic!("{out} accepted"));
            assert!(e.contains("would overwrite the input"), "{e}");
        }
        assert!(refused("a.pc2", true).is_some(), "a.pc2 --with-body writes a.body.pc2");
        assert_eq!(refused("a.pc2", false), None);
        assert_eq!(refused("other.glb", false), None);
    }
}
