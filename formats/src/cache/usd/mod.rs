//! USD animated-mesh caches, text (.usda) and binary crate (.usdc), optionally as value clips.
//!
//! # Why our own crate writer, not the `openusd` crate
//!
//! * `openusd` 0.6.0 (builds on rustc 1.95) writes `primChildren` as a token *array* instead of a
//!   `TokenVector`. Re-checked here with its own `write_usdc` example scene: usd-core 26.11 refuses the
//!   layer ("Invalid children found in primChildren field for path '/World'", "Failed to open layer").
//!   Working around that would mean patching its output.
//! * `openusd` 0.8.0 fixes that but declares rust-version 1.96 (cargo here: "openusd@0.8.0 requires
//!   rustc 1.96"): every cargo command (fmt, clippy, test, bench, README, CI) would need
//!   `--ignore-rust-version`, and a single forgotten flag breaks the build.
//! * Neither streams: both build the whole layer in memory before saving, while a farm cache of 1000
//!   frames × 30k vertices is 360 MB of points alone. Our writer appends each sample to the file as it
//!   arrives and keeps 16 bytes per sample (time + value rep), and value clips bound even that.
//! * The part of the crate format a mesh cache needs is small (tokens, strings, fields, field sets,
//!   paths, specs; token/int/double/array/dictionary/time-sample values): ~500 lines, checked bit-exact
//!   against usd-core by `tests/cache_usd.rs`, and faster than usd-core (see notes/formats-perf.md).
//!
//! # Layout of a cache
//!
//! ```text
//! /<root> (Xform, kind = component)        stage: defaultPrim, upAxis Y, metersPerUnit 1, fps, start/end
//!     /<mesh> (Mesh)  faceVertexCounts, faceVertexIndices, subdivisionScheme "none", primvars:st
//!                     points, extent, normals (vertex), velocities: one time sample per frame
//! ```
//!
//! With `clip_frames = Some(n)`, frames go to `<stem>.clips/chunk_00000.<ext>`, ... (n frames each, each
//! chunk renamed into place only when complete); `finish` stitches: `<stem>.clips/manifest.<ext>` declares
//! the animated attributes, and the file at `path` holds the topology and the clip set (`assetPaths`,
//! `active`, identity `times`, `manifestAssetPath`, `primPath`) so one stage reads every chunk.
//!
//! A render farm writes one shot's clips in separate processes: [`UsdCacheWriter::create_piece`] writes
//! only chunks, numbered from a given index, each under its final name `chunk_NNNNN` exactly as the
//! single-process writer would have written it (same bytes); [`write_clip_set`] then writes the manifest
//! and the clip-set layer once every chunk is there (`drape stitch`).

mod crate_file;
mod intcode;
mod layer;
mod usda;

use std::fs;
use std::path::{Path, PathBuf};

use crate_file::CrateWriter;
use layer::{AttrSpec, LayerSpec, PrimSpec, Specifier, Value};
use usda::UsdaWriter;

use super::error::{CacheError, CacheResult};
use super::mesh::{AnimatedMeshWriter, CacheMeta, MeshDesc, MeshFrame, UvSet, extent, validate_frames};

/// The on-disk encoding of every layer of a cache.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UsdEncoding {
    /// Text, for inspection and diffs.
    Usda,
    /// Binary crate, what farms read.
    Usdc,
}

impl UsdEncoding {
    /// `.usda` is text; `.usdc` and `.usd` are crate.
    pub fn from_path(path: &Path) -> Option<Self> {
        match crate::cache::lower_extension(path)?.as_str() {
            "usda" => Some(UsdEncoding::Usda),
            "usdc" | "usd" => Some(UsdEncoding::Usdc),
            _ => None,
        }
    }

    fn ext(self) -> &'static str {
        match self {
            UsdEncoding::Usda => "usda",
            UsdEncoding::Usdc => "usdc",
        }
    }
}

/// Sink configuration (serde, for job files), e.g. `{ "encoding": "usdc", "clip_frames": 250 }`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct UsdCacheOptions {
    pub encoding: UsdEncoding,
    /// Frames per value-clip chunk; `None` writes one layer with every sample.
    #[serde(default)]
    pub clip_frames: Option<usize>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Field {
    Points,
    Extent,
    Normals,
    Velocities,
}

impl Field {
    fn name(self) -> &'static str {
        match self {
            Field::Points => "points",
            Field::Extent => "extent",
            Field::Normals => "normals",
            Field::Velocities => "velocities",
        }
    }

    fn attr(self, samples: Option<usize>) -> AttrSpec {
        let (name, type_name, interpolation) = match self {
            Field::Points => ("points", "point3f[]", None),
            Field::Extent => ("extent", "float3[]", None),
            Field::Normals => ("normals", "normal3f[]", Some("vertex")),
            Field::Velocities => ("velocities", "vector3f[]", None),
        };
        AttrSpec {
            interpolation,
            samples,
            ..AttrSpec::declared(name, type_name)
        }
    }
}

/// Per mesh, the animated fields in stream order.
fn fields_of(m: &MeshDesc) -> Vec<Field> {
    let mut f = vec![Field::Points, Field::Extent];
    if m.has_normals {
        f.push(Field::Normals);
    }
    if m.has_velocities {
        f.push(Field::Velocities);
    }
    f
}

enum Encoder {
    Usda(UsdaWriter),
    Usdc(Box<CrateWriter>),
}

impl Encoder {
    fn create(enc: UsdEncoding, path: &Path, n_streams: usize) -> CacheResult<Self> {
        Ok(match enc {
            UsdEncoding::Usda => Encoder::Usda(UsdaWriter::create(path, n_streams)?),
            UsdEncoding::Usdc => Encoder::Usdc(Box::new(CrateWriter::create(path, n_streams)?)),
        })
    }

    fn sample(&mut self, stream: usize, time: f64, v: &[[f32; 3]]) -> CacheResult<()> {
        match self {
            Encoder::Usda(w) => w.sample_vec3f(stream, time, v),
            Encoder::Usdc(w) => w.sample_vec3f(stream, time, v),
        }
    }

    fn path(&self) -> &Path {
        match self {
            Encoder::Usda(w) => w.path(),
            Encoder::Usdc(w) => w.path(),
        }
    }

    fn finish(self, layer: &LayerSpec) -> CacheResult<PathBuf> {
        match self {
            Encoder::Usda(w) => w.finish(layer),
            Encoder::Usdc(w) => w.finish(layer),
        }
    }
}

/// One value-clip chunk of a shot: its file and the stage time of its first sample.
#[derive(Clone, Debug, PartialEq)]
pub struct ClipChunk {
    pub path: PathBuf,
    pub start: f64,
}

/// Writes a USD cache frame by frame (see the module docs for the layout and the streaming contract).
pub struct UsdCacheWriter {
    path: PathBuf,
    meta: CacheMeta,
    opts: UsdCacheOptions,
    frames: u64,
    /// The single layer, or the chunk being filled, with the time of its first sample.
    current: Option<(Encoder, f64)>,
    chunks: Vec<ClipChunk>,
    clip_dir: Option<PathBuf>,
    done: bool,
    /// Frame at which a write failed: the files are in an unknown state, only `abort` is left.
    failed: Option<u64>,
    /// A piece of a shot: the index of its first chunk; `finish` writes no manifest or clip set.
    piece: Option<usize>,
}

impl UsdCacheWriter {
    pub fn create(path: &Path, meta: &CacheMeta, opts: UsdCacheOptions) -> CacheResult<Self> {
        meta.validate(path)?;
        if opts.clip_frames == Some(0) {
            return Err(CacheError::invalid(path, "clip_frames", "must be at least 1"));
        }
        let mut w = UsdCacheWriter {
            path: path.to_path_buf(),
            meta: meta.clone(),
            opts,
            frames: 0,
            current: None,
            chunks: Vec::new(),
            clip_dir: None,
            done: false,
            failed: None,
            piece: None,
        };
        if opts.clip_frames.is_none() {
            // Open the file now so an unwritable path fails at create, not at the first frame.
            let enc = Encoder::create(opts.encoding, path, w.n_streams())?;
            w.current = Some((enc, meta.start_frame as f64));
        } else {
            let dir = w.clip_dir_path();
            fs::create_dir_all(&dir).map_err(|e| CacheError::io(&dir, "create clip directory", e))?;
            w.clip_dir = Some(dir);
        }
        Ok(w)
    }

    /// A piece of the shot at `path`: value-clip chunks only, the first numbered `first_chunk` (frame 0
    /// of `meta` is that chunk's first frame, so `meta.start_frame` is the shot's start plus
    /// `first_chunk × clip_frames`). `finish` returns the chunks; [`write_clip_set`] completes the shot.
    pub fn create_piece(path: &Path, meta: &CacheMeta, opts: UsdCacheOptions, first_chunk: usize) -> CacheResult<Self> {
        if opts.clip_frames.is_none() {
            return Err(CacheError::invalid(
                path,
                "clip_frames",
                "a piece of a shot is made of value clips: give clip_frames",
            ));
        }
        let mut w = UsdCacheWriter::create(path, meta, opts)?;
        w.piece = Some(first_chunk);
        Ok(w)
    }

    fn n_streams(&self) -> usize {
        self.meta.meshes.iter().map(|m| fields_of(m).len()).sum()
    }

    fn clip_dir_path(&self) -> PathBuf {
        let stem = self
            .path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        self.path.with_file_name(format!("{stem}.clips"))
    }

    fn clip_rel(&self, file: &Path) -> String {
        let dir = self.clip_dir_path();
        let d = dir
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let f = file
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        format!("./{d}/{f}")
    }

    fn time(&self, frame: u64) -> f64 {
        self.meta.start_frame as f64 + frame as f64
    }

    /// Stage metadata; `range` is the (start, end) time code span of the layer.
    fn layer_metadata(&self, range: (f64, f64)) -> Vec<(String, Value)> {
        let mut m = Vec::new();
        if !self.meta.provenance.is_empty() {
            let entries = self
                .meta
                .provenance
                .iter()
                .map(|(k, v)| (k.clone(), Value::String(v.clone())))
                .collect();
            m.push((
                "customLayerData".into(),
                Value::Dictionary(vec![("drape".into(), Value::Dictionary(entries))]),
            ));
        }
        m.extend([
            ("defaultPrim".into(), Value::Token(self.meta.root_name.clone())),
            ("endTimeCode".into(), Value::Double(range.1)),
            ("framesPerSecond".into(), Value::Double(self.meta.fps)),
            ("metersPerUnit".into(), Value::Double(1.0)),
            ("startTimeCode".into(), Value::Double(range.0)),
            ("timeCodesPerSecond".into(), Value::Double(self.meta.fps)),
            ("upAxis".into(), Value::Token("Y".into())),
        ]);
        m
    }

    /// The prim tree. `sampled`: attach stream indices to the animated attributes; `topology`: author the
    /// static mesh data; `clips`: root-prim clip metadata.
    fn layer(
        &self,
        range: (f64, f64),
        spec: Specifier,
        sampled: bool,
        topology: bool,
        clips: Option<Value>,
    ) -> LayerSpec {
        let mut stream = 0;
        let mut children = Vec::new();
        for m in &self.meta.meshes {
            let mut attrs = Vec::new();
            if topology {
                attrs.extend(topology_attrs(m));
            }
            for f in fields_of(m) {
                attrs.push(f.attr(sampled.then_some(stream)));
                stream += 1;
            }
            attrs.sort_by(|a, b| a.name.cmp(&b.name));
            children.push(PrimSpec {
                name: m.name.clone(),
                specifier: spec,
                type_name: (spec == Specifier::Def).then_some("Mesh"),
                metadata: Vec::new(),
                attrs,
                children: Vec::new(),
            });
        }
        let mut metadata = Vec::new();
        if topology {
            metadata.push(("kind".into(), Value::Token("component".into())));
        }
        if let Some(c) = clips {
            metadata.insert(0, ("clips".into(), c));
        }
        LayerSpec {
            metadata: self.layer_metadata(range),
            prims: vec![PrimSpec {
                name: self.meta.root_name.clone(),
                specifier: spec,
                type_name: (spec == Specifier::Def).then_some("Xform"),
                metadata,
                attrs: Vec::new(),
                children,
            }],
        }
    }

    fn close_chunk(&mut self) -> CacheResult<()> {
        if let Some((enc, start)) = self.current.take() {
            let end = self.time(self.frames - 1);
            let layer = self.layer((start, end), Specifier::Def, true, false, None);
            let path = enc.path().to_path_buf();
            enc.finish(&layer)?;
            self.chunks.push(ClipChunk { path, start });
        }
        Ok(())
    }

    fn remove_all(&mut self) {
        self.current = None; // drops temporaries
        for c in self.chunks.drain(..) {
            let _ = fs::remove_file(&c.path);
        }
        if let Some(dir) = self.clip_dir.take() {
            // A piece never wrote the manifest: it is the stitch's (or an earlier whole run's).
            if self.piece.is_none() {
                for name in ["manifest.usda", "manifest.usdc"] {
                    let _ = fs::remove_file(dir.join(name));
                }
            }
            let _ = fs::remove_dir(&dir); // only if empty: never delete what we did not write
        }
    }

    fn finish_inner(&mut self) -> CacheResult<Vec<PathBuf>> {
        if self.frames == 0 {
            return Err(CacheError::invalid(&self.path, "frames", "no frame was written"));
        }
        let range = (self.time(0), self.time(self.frames - 1));
        if self.clip_dir.is_none() {
            let (enc, _) = self.current.take().expect("single-layer encoder open");
            let layer = self.layer(range, Specifier::Def, true, true, None);
            return Ok(vec![enc.finish(&layer)?]);
        }
        self.close_chunk()?;
        if self.piece.is_some() {
            return Ok(self.chunks.iter().map(|c| c.path.clone()).collect());
        }
        let chunks = std::mem::take(&mut self.chunks);
        let r = self.write_clip_set(range, &chunks);
        self.chunks = chunks; // removed by Drop if the clip set failed
        r
    }

    /// The manifest `<stem>.clips/manifest.<ext>` and the top layer at `path` (topology and the clip
    /// set over `chunks`, in time order); returns them and the chunks, as `finish` does.
    fn write_clip_set(&self, range: (f64, f64), chunks: &[ClipChunk]) -> CacheResult<Vec<PathBuf>> {
        let dir = self.clip_dir_path();
        let ext = self.opts.encoding.ext();
        let manifest = dir.join(format!("manifest.{ext}"));
        let layer = self.layer(range, Specifier::Over, false, false, None);
        Encoder::create(self.opts.encoding, &manifest, 0)?.finish(&layer)?;
        let clips = Value::Dictionary(vec![(
            "default".into(),
            Value::Dictionary(vec![
                (
                    "active".into(),
                    Value::Vec2dArray(chunks.iter().enumerate().map(|(i, c)| [c.start, i as f64]).collect()),
                ),
                (
                    "assetPaths".into(),
                    Value::AssetPathArray(chunks.iter().map(|c| self.clip_rel(&c.path)).collect()),
                ),
                ("manifestAssetPath".into(), Value::AssetPath(self.clip_rel(&manifest))),
                ("primPath".into(), Value::String(format!("/{}", self.meta.root_name))),
                ("times".into(), Value::Vec2dArray(identity_clip_times(range))),
            ]),
        )]);
        let layer = self.layer(range, Specifier::Def, false, true, Some(clips));
        let top = Encoder::create(self.opts.encoding, &self.path, 0)?.finish(&layer)?;
        let mut files = vec![top, manifest];
        files.extend(chunks.iter().map(|c| c.path.clone()));
        Ok(files)
    }
}

/// Completes a shot whose value-clip `chunks` were written as pieces ([`UsdCacheWriter::create_piece`]):
/// writes its manifest and top layer, byte for byte what one writer of all its frames would have, and
/// returns every file of the shot (top layer, manifest, chunks). `meta` is the whole shot's (its
/// `start_frame` the first frame), `frames` its length; `chunks` must tile it in order, each file
/// complete (the caller checks them: this writes only the two layers that reference them).
pub fn write_clip_set(
    path: &Path,
    meta: &CacheMeta,
    opts: UsdCacheOptions,
    frames: u64,
    chunks: &[ClipChunk],
) -> CacheResult<Vec<PathBuf>> {
    meta.validate(path)?;
    if frames == 0 || chunks.is_empty() {
        return Err(CacheError::invalid(path, "frames", "no frame was written"));
    }
    let w = UsdCacheWriter {
        path: path.to_path_buf(),
        meta: meta.clone(),
        opts,
        frames,
        current: None,
        chunks: Vec::new(),
        clip_dir: None,
        done: true, // nothing of its own to remove on drop
        failed: None,
        piece: None,
    };
    let range = (w.time(0), w.time(frames - 1));
    w.write_clip_set(range, chunks)
}

/// Clip samples are authored at stage times, so clip time = stage time; a repeated pair would mean a
/// jump discontinuity, hence one pair for a one-frame cache.
fn identity_clip_times(range: (f64, f64)) -> Vec<[f64; 2]> {
    if range.0 == range.1 {
        vec![[range.0, range.0]]
    } else {
        vec![[range.0, range.0], [range.1, range.1]]
    }
}

/// The static attributes of a mesh.
fn topology_attrs(m: &MeshDesc) -> Vec<AttrSpec> {
    let t = &m.topology;
    let ints = |v: &[u32]| Value::IntArray(v.iter().map(|&x| x as i32).collect());
    let mut a = vec![
        AttrSpec::value("faceVertexCounts", "int[]", ints(&t.face_vertex_counts)),
        AttrSpec::value("faceVertexIndices", "int[]", ints(&t.face_vertex_indices)),
        AttrSpec {
            uniform: true,
            ..AttrSpec::value("subdivisionScheme", "token", Value::Token("none".into()))
        },
    ];
    match &t.uvs {
        None => {}
        Some(UvSet::Vertex(uv)) => a.push(AttrSpec {
            interpolation: Some("vertex"),
            ..AttrSpec::value("primvars:st", "texCoord2f[]", Value::Vec2fArray(uv.clone()))
        }),
        Some(UvSet::FaceVarying { values, indices }) => {
            a.push(AttrSpec {
                interpolation: Some("faceVarying"),
                ..AttrSpec::value("primvars:st", "texCoord2f[]", Value::Vec2fArray(values.clone()))
            });
            a.push(AttrSpec::value("primvars:st:indices", "int[]", ints(indices)));
        }
    }
    a
}

impl AnimatedMeshWriter for UsdCacheWriter {
    fn write_frame(&mut self, frames: &[MeshFrame<'_>]) -> CacheResult<()> {
        if let Some(f) = self.failed {
            return Err(CacheError::failed_earlier(&self.path, f));
        }
        // Bad input is refused before anything is written, so the cache stays usable.
        validate_frames(&self.path, self.frames, &self.meta, frames)?;
        let r = self.write_valid_frame(frames);
        if r.is_err() {
            self.failed = Some(self.frames);
        }
        r
    }

    fn finish(mut self: Box<Self>) -> CacheResult<Vec<PathBuf>> {
        if let Some(f) = self.failed {
            return Err(CacheError::failed_earlier(&self.path, f));
        }
        let r = self.finish_inner();
        if r.is_ok() {
            self.done = true;
        }
        r // on error, Drop removes everything written
    }

    fn abort(self: Box<Self>) {}
}

impl UsdCacheWriter {
    fn write_valid_frame(&mut self, frames: &[MeshFrame<'_>]) -> CacheResult<()> {
        let (frame, time) = (self.frames, self.time(self.frames));
        if self.current.is_none() {
            let dir = self.clip_dir.clone().expect("clip mode");
            let index = self.piece.unwrap_or(0) + self.chunks.len();
            let p = dir.join(format!("chunk_{index:05}.{}", self.opts.encoding.ext()));
            let enc =
                Encoder::create(self.opts.encoding, &p, self.n_streams()).map_err(|e| e.at_frame(frame, "chunk"))?;
            self.current = Some((enc, time));
        }
        let (enc, _) = self.current.as_mut().expect("encoder open");
        let mut stream = 0;
        for (f, m) in frames.iter().zip(&self.meta.meshes) {
            for field in fields_of(m) {
                let ext;
                let v: &[[f32; 3]] = match field {
                    Field::Points => f.points,
                    Field::Extent => {
                        ext = extent(f.points);
                        &ext
                    }
                    Field::Normals => f.normals.expect("validated"),
                    Field::Velocities => f.velocities.expect("validated"),
                };
                enc.sample(stream, time, v)
                    .map_err(|e| e.at_frame(frame, field.name()))?;
                stream += 1;
            }
        }
        self.frames += 1;
        if let Some(n) = self.opts.clip_frames
            && self.frames.is_multiple_of(n as u64)
        {
            self.close_chunk().map_err(|e| e.at_frame(frame, "chunk"))?;
        }
        Ok(())
    }
}

impl Drop for UsdCacheWriter {
    fn drop(&mut self) {
        if !self.done {
            self.remove_all();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sink configuration as a job file spells it.
    #[test]
    fn config_example_parses() {
        let o: UsdCacheOptions = serde_json::from_str(r#"{ "encoding": "usdc", "clip_frames": 250 }"#).unwrap();
        assert_eq!(
            o,
            UsdCacheOptions {
                encoding: UsdEncoding::Usdc,
                clip_frames: Some(250)
            }
        );
        let o: UsdCacheOptions = serde_json::from_str(r#"{ "encoding": "usda" }"#).unwrap();
        assert_eq!(o.clip_frames, None);
        assert_eq!(UsdEncoding::from_path(Path::new("a/b.usd")), Some(UsdEncoding::Usdc));
        assert_eq!(UsdEncoding::from_path(Path::new("b.usda")), Some(UsdEncoding::Usda));
        assert_eq!(UsdEncoding::from_path(Path::new("b.abc")), None);
    }

    #[test]
    fn one_frame_clip_times_have_no_discontinuity() {
        assert_eq!(identity_clip_times((4.0, 4.0)), vec![[4.0, 4.0]]);
        assert_eq!(identity_clip_times((0.0, 9.0)), vec![[0.0, 0.0], [9.0, 9.0]]);
    }
}
