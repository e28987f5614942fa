//! `CacheSink`: the animation caches of each sequence, by output kind — USD (.usdc/.usda/.usd,
//! optionally as value-clip chunks), glTF binary (.glb: the garment as morph targets, the body as a
//! skinned mesh animated by its joints), PC2 (one mesh per file: with the body, the body goes to
//! `NAME.body.pc2` beside) and OBJ (a folder of per-frame OBJs, the body as a second `o` group).
//! Garment first, then the body.
//!
//! USD meshes carry `velocities` (m/s, what renderers use for motion blur): the central difference
//! of the neighbouring frames' points times the frame rate, one-sided at the first and last frame
//! (zero for a one-frame sequence). So each frame is written when the next one arrives: the sink
//! holds one frame back, and the last writes both. Value-clip chunks get the same velocities as one
//! layer would (the difference reaches across chunk boundaries). glTF has no velocity attribute and
//! PC2 stores positions only.

use std::path::{Path, PathBuf};

use drape_body::BodyModel;
use drape_body::garment::mesh::{CornerUv, vertex_normals};
use drape_formats::cache::{
    AnimatedMeshWriter, CacheMeta, GltfCacheDesc, GltfCacheWriter, MeshDesc, MeshFrame, MeshTopology, Skeleton,
    SkinnedMeshDesc, Trs, UsdCacheOptions, UsdCacheWriter, UvSet, create_writer,
};
use drape_pipeline::FrameMeta;

use crate::drape::ChunkWindow;
use crate::frame::DrapedFrame;
use crate::output::OutputKind;
use crate::sequence::Sequence;
use crate::sinks::per_sequence::{Finished, SequenceSink, SinkError};

/// One open cache file and which meshes each of its frames carries.
struct Cache {
    writer: Writer,
    garment: bool,
    /// The body as a mesh of points each frame (USD, PC2; GLB when it cannot be skinned).
    body_points: bool,
    /// The format stores velocities (USD).
    velocities: bool,
}

/// Per-point vectors of one frame for the garment `[N][3]` and the body `[V][3]`: points (m) or
/// velocities (m/s).
pub(crate) struct MeshPoints {
    pub(crate) garment: Vec<[f32; 3]>,
    pub(crate) body: Vec<[f32; 3]>,
}

/// Where a cache came from (USD `customLayerData["drape"]`, glTF `asset.extras.drape`): the
/// generator and the motion as an absolute path, then `more`.
pub fn provenance(motion: &Path, more: impl IntoIterator<Item = (&'static str, String)>) -> Vec<(String, String)> {
    let motion = std::fs::canonicalize(motion).unwrap_or_else(|_| motion.to_path_buf());
    [
        ("generator", concat!("drape ", env!("CARGO_PKG_VERSION")).to_string()),
        ("motion", motion.display().to_string()),
    ]
    .into_iter()
    .chain(more)
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// Per point `(next − previous) · fps / 2`, or the one-sided difference where a neighbour is
/// missing (zero with neither). `[N][3]` metres in, metres per second out.
pub fn point_velocities(
    previous: Option<&[[f32; 3]]>,
    current: &[[f32; 3]],
    next: Option<&[[f32; 3]]>,
    fps: f64,
) -> Vec<[f32; 3]> {
    let (a, b, scale) = match (previous, next) {
        (Some(p), Some(n)) => (p, n, fps / 2.0),
        (Some(p), None) => (p, current, fps),
        (None, Some(n)) => (current, n, fps),
        (None, None) => return vec![[0.0; 3]; current.len()],
    };
    a.iter()
        .zip(b)
        .map(|(a, b)| std::array::from_fn(|k| ((b[k] as f64 - a[k] as f64) * scale) as f32))
        .collect()
}

enum Writer {
    Any(Box<dyn AnimatedMeshWriter>),
    /// A GLB whose body is skinned: frames carry the joints' local transforms.
    SkinnedGlb(Box<GltfCacheWriter>),
}

/// Writes the caches of each sequence (run through [`PerSequence`](crate::sinks::PerSequence)).
pub struct CacheSink {
    /// USD value clips of this many frames; `None` writes one layer.
    pub clip_frames: Option<usize>,
    /// A farm chunk: only its frames are written (USD as value-clip pieces), the others are context.
    chunk: Option<ChunkWindow>,
}

/// The caches open for one sequence.
pub struct OpenCaches {
    caches: Vec<Cache>,
    /// The frame not written yet (its velocities need the next), and the points of the one before
    /// it (garment, body).
    held: Option<DrapedFrame>,
    before: Option<MeshPoints>,
}

/// The body as a glTF skinned mesh: bind pose = the shaped rest body, one glTF joint per body joint
/// with world-aligned rest frames (SMPL's convention), so that glTF's skinning reproduces the body's
/// linear blend skinning exactly. `None` when it cannot (pose blend shapes, more than 4 influences).
pub fn gltf_body(model: &BodyModel, betas: &[f32]) -> Option<SkinnedMeshDesc> {
    if model.posedirs.is_some() || model.skin.per_vertex > 4 {
        return None;
    }
    let rest = model.joints(betas); // [J] metres
    let k = model.skin.per_vertex;
    let n = model.num_vertices();
    let (mut joints, mut weights) = (vec![[0u16; 4]; n], vec![[0f32; 4]; n]);
    for v in 0..n {
        for s in 0..k {
            joints[v][s] = model.skin.joints[v * k + s];
            weights[v][s] = model.skin.weights[v * k + s];
        }
    }
    let local = |j: usize| match model.parents[j] {
        None => rest[j],
        Some(p) => rest[j] - rest[p],
    };
    Some(SkinnedMeshDesc {
        name: "body".into(),
        topology: MeshTopology::triangles(n, &model.faces),
        bind_points: model.shaped(betas).iter().map(|p| p.to_array()).collect(),
        bind_normals: None,
        joints,
        weights,
        skeleton: Skeleton {
            joint_names: model.joint_names.iter().map(|s| identifier(s)).collect(),
            parents: model.parents.clone(),
            inverse_bind: rest
                .iter()
                .map(|j| [1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., -j.x, -j.y, -j.z, 1.])
                .collect(),
            rest: (0..rest.len())
                .map(|j| Trs {
                    translation: local(j).to_array(),
                    ..Trs::IDENTITY
                })
                .collect(),
        },
    })
}

/// The joints' local transforms of a pose for [`gltf_body`]'s skeleton.
fn joint_trs(model: &BodyModel, betas: &[f32], pose: &drape_body::BodyPose) -> Vec<Trs> {
    let rest = model.joints(betas);
    (0..rest.len())
        .map(|j| {
            let t = match model.parents[j] {
                None => rest[j] + pose.trans,
                Some(p) => rest[j] - rest[p],
            };
            Trs {
                translation: t.to_array(),
                rotation: pose.rotations[j].to_array(),
                scale: [1.0; 3],
            }
        })
        .collect()
}

/// glTF node names: identifiers (other characters become `_`).
fn identifier(s: &str) -> String {
    let mut out: String = s
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' })
        .collect();
    if !out.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_') {
        out.insert(0, '_');
    }
    out
}

impl CacheSink {
    pub fn new(clip_frames: Option<usize>) -> CacheSink {
        CacheSink {
            clip_frames,
            chunk: None,
        }
    }

    /// Write only a farm chunk of the sequence (see [`ChunkWindow`]).
    pub fn with_chunk(mut self, chunk: Option<ChunkWindow>) -> CacheSink {
        self.chunk = chunk;
        self
    }

    /// The USD cache's description of a sequence, as [`CacheSink`] writes it: the garment (and the body)
    /// with velocities, frames from `start_frame`; `draped_with` is "model" or "baseline". `drape stitch`
    /// writes a farm job's clip-set layers from it.
    pub fn usd_meta(seq: &Sequence, start_frame: usize, draped_with: &str) -> CacheMeta {
        let (garment, body) = mesh_descs(seq);
        let moving = |m: MeshDesc| MeshDesc {
            has_velocities: true,
            ..m
        };
        let mut meshes = vec![moving(garment)];
        if seq.with_body {
            meshes.push(moving(body));
        }
        cache_meta(seq, start_frame, draped_with, meshes)
    }

    /// The PC2 cache of the garment (or, with `body`, of the body) of a sequence from `start_frame`, as
    /// frames of points.
    pub fn pc2_meta(seq: &Sequence, start_frame: usize, body: bool) -> CacheMeta {
        let (garment, body_mesh) = mesh_descs(seq);
        let draped_with = if seq.model.is_some() { "model" } else { "baseline" };
        // Points only: PC2 stores nothing else (its header is the same either way).
        let mesh = MeshDesc {
            has_normals: false,
            ..if body { body_mesh } else { garment }
        };
        cache_meta(seq, start_frame, draped_with, vec![mesh])
    }

    fn open_caches(&self, seq: &Sequence) -> Result<Vec<Cache>, SinkError> {
        let (garment, body) = mesh_descs(seq);
        let model = &seq.assets.model;
        let body_uvs = body.topology.uvs.clone();
        let draped_with = if seq.model.is_some() { "model" } else { "baseline" };
        let start = self.chunk.as_ref().map_or(seq.frames.start, |c| c.frames.start);
        let meta = |meshes: Vec<MeshDesc>| cache_meta(seq, start, draped_with, meshes);
        let mut caches: Vec<Cache> = Vec::new();
        let result = (|| {
            for out in &seq.spec.outputs {
                match out.kind() {
                    OutputKind::Usdc | OutputKind::Usda | OutputKind::Usd => {
                        let meta = CacheSink::usd_meta(seq, start, draped_with);
                        let writer: Box<dyn AnimatedMeshWriter> = match (&self.chunk, out.kind().usd_encoding()) {
                            (Some(c), Some(encoding)) => Box::new(UsdCacheWriter::create_piece(
                                out,
                                &meta,
                                UsdCacheOptions {
                                    encoding,
                                    clip_frames: self.clip_frames,
                                },
                                c.clip,
                            )?),
                            _ => create_writer(out, &meta, self.clip_frames)?,
                        };
                        caches.push(Cache {
                            writer: Writer::Any(writer),
                            garment: true,
                            body_points: seq.with_body,
                            velocities: true,
                        });
                    }
                    OutputKind::Glb => {
                        let skinned = if seq.with_body {
                            gltf_body(model, &seq.betas).map(|mut b| {
                                b.topology.uvs = body_uvs.clone();
                                b
                            })
                        } else {
                            None
                        };
                        let points = seq.with_body && skinned.is_none();
                        let mut meshes = vec![garment.clone()];
                        if points {
                            meshes.push(body.clone());
                        }
                        let desc = GltfCacheDesc {
                            meta: meta(meshes),
                            skinned: skinned.clone(),
                        };
                        let w = Box::new(GltfCacheWriter::create(out, &desc)?);
                        caches.push(Cache {
                            writer: if skinned.is_some() {
                                Writer::SkinnedGlb(w)
                            } else {
                                Writer::Any(w)
                            },
                            garment: true,
                            body_points: points,
                            velocities: false,
                        });
                    }
                    OutputKind::Pc2 => {
                        caches.push(Cache {
                            writer: Writer::Any(create_writer(out, &meta(vec![garment.clone()]), None)?),
                            garment: true,
                            body_points: false,
                            velocities: false,
                        });
                        if seq.with_body {
                            let bp = body_cache_path(out);
                            caches.push(Cache {
                                writer: Writer::Any(create_writer(&bp, &meta(vec![body.clone()]), None)?),
                                garment: false,
                                body_points: true,
                                velocities: false,
                            });
                        }
                    }
                    OutputKind::Obj => {
                        let mut meshes = vec![garment.clone()];
                        if seq.with_body {
                            meshes.push(body.clone());
                        }
                        caches.push(Cache {
                            writer: Writer::Any(create_writer(out, &meta(meshes), None)?),
                            garment: true,
                            body_points: seq.with_body,
                            velocities: false,
                        });
                    }
                    OutputKind::Png => {}
                }
            }
            Ok::<(), drape_formats::cache::CacheError>(())
        })();
        match result {
            Ok(()) => Ok(caches),
            Err(e) => {
                caches.into_iter().for_each(|c| c.abort());
                Err(e.into())
            }
        }
    }
}

/// The garment's and the body's mesh descriptions (normals, no velocities).
fn mesh_descs(seq: &Sequence) -> (MeshDesc, MeshDesc) {
    let garment = MeshDesc {
        name: "garment".into(),
        topology: MeshTopology {
            uvs: seq.garment_uv.as_ref().map(uv_set),
            ..MeshTopology::triangles(seq.garment.num_vertices(), &seq.garment.faces)
        },
        has_normals: true,
        has_velocities: false,
    };
    let model = &seq.assets.model;
    let body = MeshDesc {
        name: "body".into(),
        topology: MeshTopology {
            uvs: seq.assets.body_uv().map(uv_set),
            ..MeshTopology::triangles(model.num_vertices(), &model.faces)
        },
        has_normals: true,
        has_velocities: false,
    };
    (garment, body)
}

/// A cache of `meshes` of the sequence, its first frame `start_frame`, with its provenance.
fn cache_meta(seq: &Sequence, start_frame: usize, draped_with: &str, meshes: Vec<MeshDesc>) -> CacheMeta {
    CacheMeta {
        root_name: "Drape".into(),
        fps: seq.fps,
        start_frame: start_frame as i64,
        meshes,
        provenance: provenance(
            &seq.spec.motion,
            [
                ("sequence", seq.name().to_string()),
                ("garment", seq.spec.garment.to_string()),
                ("draped_with", draped_with.to_string()),
            ],
        ),
    }
}

/// `STEM.body.pc2` beside a `.pc2` garment cache (`drape run` and `drape simulate` with the body).
pub fn body_cache_path(out: &Path) -> PathBuf {
    let stem = out
        .file_stem()
        .map_or("garment".into(), |s| s.to_string_lossy().into_owned());
    out.with_file_name(format!("{stem}.body.pc2"))
}

/// Per-corner UVs in the cache writers' form (v up, as USD's `st`; the glTF writer flips it).
pub fn uv_set(u: &CornerUv) -> UvSet {
    UvSet::FaceVarying {
        values: u.values.iter().map(|v| v.to_array()).collect(),
        indices: u.indices.clone(),
    }
}

impl Cache {
    /// `body_normals`: [V] unit normals of the posed body, where a cache holds its points.
    fn write(
        &mut self,
        f: &DrapedFrame,
        v: &MeshPoints,
        body_normals: &[[f32; 3]],
    ) -> Result<(), drape_formats::cache::CacheError> {
        let mut frames = Vec::with_capacity(2);
        if self.garment {
            frames.push(MeshFrame {
                points: &f.garment,
                normals: Some(&f.normals),
                velocities: self.velocities.then_some(&v.garment[..]),
            });
        }
        if self.body_points {
            frames.push(MeshFrame {
                normals: Some(body_normals),
                velocities: self.velocities.then_some(&v.body[..]),
                ..MeshFrame::points(&f.body)
            });
        }
        match &mut self.writer {
            Writer::Any(w) => w.write_frame(&frames),
            Writer::SkinnedGlb(w) => {
                let trs = joint_trs(&f.seq.assets.model, &f.seq.betas, &f.pose);
                w.write_posed_frame(&frames, Some(&trs))
            }
        }
    }

    fn finish(self) -> Result<Vec<PathBuf>, drape_formats::cache::CacheError> {
        match self.writer {
            Writer::Any(w) => w.finish(),
            Writer::SkinnedGlb(w) => AnimatedMeshWriter::finish(w),
        }
    }

    fn abort(self) {
        match self.writer {
            Writer::Any(w) => w.abort(),
            Writer::SkinnedGlb(w) => AnimatedMeshWriter::abort(w),
        }
    }
}

impl CacheSink {
    /// Writes `f` to every open cache; with `moving`, its velocities from the frame before it
    /// (`open.before`) and `next` (one-sided where either is missing).
    fn write_to_caches(
        &self,
        open: &mut OpenCaches,
        f: &DrapedFrame,
        next: Option<&DrapedFrame>,
        moving: bool,
    ) -> Result<(), SinkError> {
        if self.chunk.as_ref().is_some_and(|c| !c.frames.contains(&f.motion_frame)) {
            return Ok(()); // a context frame: only a neighbour of the chunk's own
        }
        let seq = &f.seq;
        let fail = |source| SinkError::Frame {
            frame: f.motion_frame,
            source,
        };
        let before = open.before.as_ref();
        let v = if moving {
            MeshPoints {
                garment: point_velocities(
                    before.map(|b| &b.garment[..]),
                    &f.garment,
                    next.map(|n| &n.garment[..]),
                    seq.fps,
                ),
                body: point_velocities(before.map(|b| &b.body[..]), &f.body, next.map(|n| &n.body[..]), seq.fps),
            }
        } else {
            MeshPoints {
                garment: Vec::new(),
                body: Vec::new(),
            }
        };
        let caches = &mut open.caches;
        let body_normals: Vec<[f32; 3]> = if caches.iter().any(|c| c.body_points) {
            let body: Vec<glam::Vec3> = f.body.iter().map(|&p| p.into()).collect();
            vertex_normals(&body, &seq.assets.model.faces)
                .iter()
                .map(|n| n.to_array())
                .collect()
        } else {
            Vec::new()
        };
        for c in caches.iter_mut() {
            c.write(f, &v, &body_normals).map_err(fail)?;
        }
        Ok(())
    }
}

impl SequenceSink for CacheSink {
    type Open = OpenCaches;

    fn open(&mut self, seq: &Sequence) -> Result<OpenCaches, SinkError> {
        Ok(OpenCaches {
            caches: self.open_caches(seq)?,
            held: None,
            before: None,
        })
    }

    fn write(&mut self, open: &mut OpenCaches, meta: &FrameMeta, f: &DrapedFrame) -> Result<(), SinkError> {
        // Only caches that store velocities need a frame held back until the next arrives.
        let moving = open.caches.iter().any(|c| c.velocities);
        if let Some(h) = open.held.take() {
            self.write_to_caches(open, &h, Some(f), moving)?;
            open.before = Some(MeshPoints {
                garment: h.garment,
                body: h.body,
            });
        }
        if moving && !meta.last {
            open.held = Some(f.clone());
            return Ok(());
        }
        self.write_to_caches(open, f, None, moving)
    }

    fn finish(&mut self, open: OpenCaches, _seq: &Sequence) -> Result<Finished, SinkError> {
        let mut files = Vec::new();
        let mut error = None;
        for c in open.caches {
            if error.is_some() {
                c.abort();
                continue;
            }
            match c.finish() {
                Ok(fs) => files.extend(fs),
                Err(e) => error = Some(e),
            }
        }
        match error {
            Some(e) => Err(e.into()),
            None => Ok(Finished::files(files)),
        }
    }

    fn abort(&mut self, open: OpenCaches) {
        open.caches.into_iter().for_each(|c| c.abort());
    }
}
