//! The training data set (DESIGN.md §3b, `drape dataset build`): from a simulated data set
//! (`drape_sim::dataset`), every frame brought into canonical space and encoded as the pyramid's UV
//! images at the model's atlas resolution, with a split by whole motion; and the loader that reads it
//! back into batches.
//!
//! ```text
//! DIR/index.json               TrainingIndex: atlas size, target, validation motions, garments, items
//! DIR/garments/NAME.img        the garment's template xyz [3, H, W] then its mask [H, W], f32 LE
//! DIR/items/ID.img             per frame: target, normals, contact offset, contact normal [3, H, W]
//!                              each f16, then body [3, H, W] f32
//! DIR/items/ID.cues            per frame: the motion cues [CUES] f32 LE (drape_body::motion_cues;
//!                              a set built before them gets them from `drape dataset build` again,
//!                              which writes only what is missing)
//! ```
//!
//! Per frame (DESIGN.md §2): the simulated garment (world space) has the global orientation removed
//! and is unposed and unshaped by the closed-form inverse of each vertex's blended transform
//! (`drape_body::unpose`; no refinement is needed since our body's pose correctives do not depend on
//! the garment: the residual of skinning the result back is printed, in mm, and is float rounding).
//! The target is the canonical garment's offset from its template (`UvTarget::TemplateOffset`),
//! the condition images are the posed body in canonical space and the simulated garment's canonical
//! normals; all are rasterised at 512×256, inpainted and downscaled exactly as `drape run`'s encode
//! stage makes its conditions (the same functions), so training sees what inference sees.
//!
//! Storage: offsets and normals in float16 (offsets stay under 0.2 m, where float16's step is
//! 0.12 mm at worst and 0.03 mm at 5 cm; measured per build and printed), the body in float32 (its
//! coordinates reach 1.7 m, where float16's step would be 1 mm). Built once rather than on the fly in
//! the loader: rasterising a frame's three images at 512×256 costs about as much as a tenth of a
//! small-config training step on the same two cores, and the loader then only converts.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use drape_body::garment::mesh::vertex_normals;
use drape_body::motion_cues::{CUES, CUES_VERSION, motion_cues};
use drape_body::retarget::Retargeter;
use drape_body::unpose::GarmentFrame;
use drape_body::uv::RasterPlan;
use drape_body::uv::atlas::{HEIGHT, WIDTH};
use drape_body::uv::encode::whole_topology;
use drape_body::{BodyModel, BodyPose};
use drape_formats::cache::pc2::read_pc2;
use drape_formats::motion::{Motion, read_motion, standard_rate};
use drape_pipeline::CancelToken;
use drape_sim::dataset::{self, DatasetIndex, ItemRecord};
use glam::Vec3;
use half::f16;
use serde::{Deserialize, Serialize};

use crate::garment::{BodyAssets, GarmentSpec, LoadedGarment};
use crate::pyramids::{at_resolution, channel_first};

pub const FORMAT: &str = "drape-training-set";
/// v3: every frame carries its body contact planes (the collision term's); sets of v1 and v2 must
/// be built anew.
pub const VERSION: u32 = 3;
pub const INDEX_FILE: &str = "index.json";

#[derive(Debug, thiserror::Error)]
pub enum TrainingSetError {
    #[error("{}: {action}: {source}", path.display())]
    Io {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    #[error(transparent)]
    Dataset(#[from] dataset::DatasetError),
    #[error(transparent)]
    Garment(#[from] crate::garment::GarmentError),
    #[error(transparent)]
    Asset(#[from] crate::garment::AssetError),
    #[error("{}: {source}", path.display())]
    Body {
        path: PathBuf,
        #[source]
        source: Box<SourceBodyError>,
    },
    #[error("cancelled")]
    Cancelled,
}

/// The body a simulated data set was made on could not be loaded.
#[derive(Debug, thiserror::Error)]
#[error("body `{body}`: {source}")]
pub struct SourceBodyError {
    pub body: String,
    #[source]
    pub source: drape_body::default_body::LoadError,
}

fn io_err<'a>(path: &'a Path, action: &'static str) -> impl FnOnce(std::io::Error) -> TrainingSetError + 'a {
    move |source| TrainingSetError::Io {
        path: path.to_path_buf(),
        action,
        source,
    }
}

fn invalid(path: &Path, message: impl Into<String>) -> TrainingSetError {
    TrainingSetError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Which side of the split an item is on.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    Train,
    Val,
}

/// A split name that is neither `train` nor `val`.
#[derive(Debug, thiserror::Error)]
#[error("split `{0}`: expected train or val")]
pub struct UnknownSplit(pub String);

impl Split {
    pub fn parse(s: &str) -> Result<Split, UnknownSplit> {
        match s {
            "train" => Ok(Split::Train),
            "val" => Ok(Split::Val),
            other => Err(UnknownSplit(other.into())),
        }
    }
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct GarmentEntry {
    /// The garment's name (its template file's stem in the simulated data set).
    pub name: String,
    /// The template OBJ in the simulated data set (absolute or relative to the working directory).
    pub template: PathBuf,
    /// Its image file, relative to the training set folder.
    pub image: String,
    /// Garment pixels at the atlas resolution.
    pub pixels: usize,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct TrainingItem {
    pub id: String,
    /// The motion file's stem (the unit of the split).
    pub motion: String,
    /// Index into [`TrainingIndex::garments`].
    pub garment: usize,
    pub fabric: String,
    pub split: Split,
    pub frames: usize,
    /// The image file, relative to the training set folder.
    pub file: String,
    /// Largest distance between the simulated garment and its canonical form skinned back (mm).
    pub unpose_residual_mm: f32,
    /// Largest error float16 storage puts on a target offset (mm; the normals' is an angle under 0.03°).
    pub f16_error_mm: f32,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct TrainingIndex {
    pub format: String,
    pub version: u32,
    /// The simulated data set it was built from.
    pub source: PathBuf,
    /// `[H, W]` of every image.
    pub atlas: [usize; 2],
    /// What the target image holds (`template_offset`).
    pub target: drape_model::config::UvTarget,
    /// Motion stems held out for validation: never trained on.
    pub val_motions: Vec<String>,
    pub garments: Vec<GarmentEntry>,
    pub items: Vec<TrainingItem>,
    /// `drape_body::motion_cues::CUES_VERSION` of the items' cues; none in a set built before the
    /// version was recorded (its cues are remade by the next build).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cues_version: Option<u32>,
}

impl TrainingIndex {
    pub fn read(dir: &Path) -> Result<TrainingIndex, TrainingSetError> {
        let path = dir.join(INDEX_FILE);
        let index: TrainingIndex = dataset::read_json(&path)?;
        if index.format != FORMAT || index.version != VERSION {
            return Err(invalid(
                &path,
                format!(
                    "format {} v{}, expected {FORMAT} v{VERSION} (build it anew with `drape dataset build` \
                     into an empty --out)",
                    index.format, index.version
                ),
            ));
        }
        Ok(index)
    }

    pub fn frames(&self, split: Split) -> usize {
        self.items.iter().filter(|i| i.split == split).map(|i| i.frames).sum()
    }
}

/// A build: which simulated data set, where to, at what resolution, which motions are held out.
pub struct BuildJob {
    pub sim: PathBuf,
    pub out: PathBuf,
    pub atlas: [usize; 2],
    pub val_motions: Vec<String>,
    /// Items built in parallel.
    pub jobs: usize,
}

/// What happened to one item.
#[derive(Clone, Debug)]
pub enum BuildOutcome {
    Built(TrainingItem),
    /// Complete from an earlier build.
    Skipped(TrainingItem),
}

/// Channels of f16 per frame (target, normals, contact offset, contact normal), then 3 of f32.
const HALF_CHANNELS: usize = 12;

/// Little-endian f32s, as every float array of the set is stored (a trailing partial value is none).
fn f32s_le(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// An item's motion-cue file, relative to the set's folder.
fn cues_file(id: &str) -> String {
    format!("items/{id}.cues")
}

fn frame_bytes(hw: usize) -> usize {
    hw * (HALF_CHANNELS * 2 + 3 * 4)
}

fn motion_stem(motion: &str) -> String {
    Path::new(motion)
        .file_stem()
        .map_or_else(|| motion.to_string(), |s| s.to_string_lossy().into_owned())
}

/// The body model a simulated data set was made on: the embedded default, or the file its index names.
pub fn source_body(src: &DatasetIndex) -> Result<BodyModel, SourceBodyError> {
    crate::body::default_body::load_body((src.body != crate::garment::DEFAULT_BODY_NAME).then(|| Path::new(&src.body)))
        .map_err(|source| SourceBodyError {
            body: src.body.clone(),
            source,
        })
}

/// The side of the split a motion is on. A left-right mirror (`STEM_mirror`, from
/// scripts/mirror_deepmimic.py) and a perturbed variant (`STEM_pK`, scripts/perturb_deepmimic.py)
/// go with their original: each is the same performance, and training on it would leak the
/// validation motion into training.
pub fn split_of(motion: &str, val_motions: &[String]) -> Split {
    let original = original_motion(motion);
    if val_motions.iter().any(|v| v == motion || v == original) {
        Split::Val
    } else {
        Split::Train
    }
}

/// The stem suffix of a mirrored motion.
pub const MIRROR_SUFFIX: &str = "_mirror";

/// The motion a variant was made from: `STEM_pK` (K digits) and then `STEM_mirror` stripped, in
/// that order (a perturbed mirror is `STEM_mirror_pK`); any other stem is its own original.
pub fn original_motion(stem: &str) -> &str {
    let unperturbed = match stem.rsplit_once("_p") {
        Some((base, k)) if !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()) => base,
        _ => stem,
    };
    unperturbed.strip_suffix(MIRROR_SUFFIX).unwrap_or(unperturbed)
}

/// One garment of the source data set, ready to encode frames with.
struct GarmentEncoder {
    name: String,
    template_path: PathBuf,
    loaded: LoadedGarment,
    /// The garment's raster plan at 512×256.
    plan: RasterPlan,
    /// The whole topology's pseudo-garment (the body image's support), its binding and plan.
    body_plan: RasterPlan,
    body_binding: drape_body::garment::SkinBinding,
    body_rest: Vec<Vec3>,
    binding: drape_body::garment::SkinBinding,
    /// Template `[3, H, W]` and mask `[H, W]` at the target resolution.
    template: Vec<f32>,
    mask: Vec<f32>,
}

impl GarmentEncoder {
    fn new(assets: &BodyAssets, template_path: &Path, atlas_hw: [usize; 2]) -> Result<Self, TrainingSetError> {
        let loaded = assets.garment(&GarmentSpec::Obj(template_path.to_path_buf()))?;
        let atlas = loaded.topology.atlas(&assets.model)?;
        let g = &loaded.garment;
        let plan = RasterPlan::new(atlas, g, HEIGHT, WIDTH);
        let body = whole_topology(&loaded.topology.topology);
        let body_plan = RasterPlan::new(atlas, &body, HEIGHT, WIDTH);
        let body_binding = loaded.topology.topology.binding.subset(&body.vertices);
        let binding = loaded.topology.topology.binding.subset(&g.vertices);
        let [h, w] = atlas_hw;
        let t = at_resolution(plan.rasterize(&flat(&g.rest), 3), h, w);
        Ok(GarmentEncoder {
            name: template_path
                .file_stem()
                .map_or_else(String::new, |s| s.to_string_lossy().into_owned()),
            template_path: template_path.to_path_buf(),
            mask: t.mask.clone(),
            template: channel_first(&t),
            plan,
            body_plan,
            body_binding,
            body_rest: body.rest,
            binding,
            loaded,
        })
    }
}

fn flat(v: &[Vec3]) -> Vec<f32> {
    v.iter().flat_map(|p| p.to_array()).collect()
}

/// The images of one frame: target offsets, normals, the body contact planes and the body (each
/// `[3, H, W]`), with the largest unpose residual (m). The same functions as the encode stage of
/// `drape run`.
pub struct FrameImages {
    pub target: Vec<f32>,
    pub normals: Vec<f32>,
    /// Per pixel, the posed body's tangent plane nearest the simulated garment, in the pixel's
    /// canonical frame (`GarmentFrame::unpose_planes`): its point as an offset from the template
    /// (m) and its normal (`(x − template − offset)·normal` is the posed gap of a canonical `x`;
    /// zero normal: no body within reach). What the collision term measures against.
    pub contact_offset: Vec<f32>,
    pub contact_normal: Vec<f32>,
    pub body: Vec<f32>,
    pub residual: f32,
}

fn encode_frame(
    model: &BodyModel,
    ge: &GarmentEncoder,
    pose: &BodyPose,
    posed: &[Vec3],
    atlas_hw: [usize; 2],
) -> FrameImages {
    let [h, w] = atlas_hw;
    let g = &ge.loaded.garment;
    let frame = GarmentFrame::new(model, &ge.binding, &[], pose);
    let canonical = frame.unpose(posed); // [N] metres, canonical
    let residual = frame
        .skin(&canonical)
        .iter()
        .zip(posed)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    let offsets: Vec<Vec3> = canonical.iter().zip(&g.rest).map(|(c, r)| *c - *r).collect();
    let normals = vertex_normals(&canonical, &g.faces);
    let (contact_offset, contact_normal) = contact_planes(model, &frame, pose, posed, &g.rest);
    let bframe = GarmentFrame::new(model, &ge.body_binding, &[], pose);
    let body = bframe.skin_canonical(&ge.body_rest); // [Vb] metres, canonical posed space
    let img = |plan: &RasterPlan, v: &[Vec3]| channel_first(&at_resolution(plan.rasterize(&flat(v), 3), h, w));
    FrameImages {
        target: img(&ge.plan, &offsets),
        normals: img(&ge.plan, &normals),
        contact_offset: img(&ge.plan, &contact_offset),
        contact_normal: img(&ge.plan, &contact_normal),
        body: img(&ge.body_plan, &body),
        residual,
    }
}

/// Per garment vertex, the posed body's closest point and normal to the simulated vertex, brought
/// into the vertex's canonical frame: (point − rest vertex, plane normal); a vertex with no body
/// surface within reach gets a zero normal (no constraint) and a zero offset.
fn contact_planes(
    model: &BodyModel,
    frame: &GarmentFrame,
    pose: &BodyPose,
    posed: &[Vec3],
    rest: &[Vec3],
) -> (Vec<Vec3>, Vec<Vec3>) {
    let body = model.pose(&[], pose).vertices; // [Vb] world m
    let closest = crate::post::closest_body_points(posed, &body, &model.faces);
    let (q, n): (Vec<Vec3>, Vec<Vec3>) = closest
        .iter()
        .zip(posed)
        .map(|(c, &p)| c.unwrap_or((p, Vec3::ZERO)))
        .unzip();
    let (b, m) = frame.unpose_planes(&q, &n);
    let found = |i: usize| closest[i].is_some();
    (
        (0..b.len())
            .map(|i| if found(i) { b[i] - rest[i] } else { Vec3::ZERO })
            .collect(),
        (0..m.len()).map(|i| if found(i) { m[i] } else { Vec3::ZERO }).collect(),
    )
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TrainingSetError> {
    drape_formats::atomic::write_bytes(path, bytes).map_err(|e| io_err(&e.path, e.what)(e.source))
}

/// Builds the training set; items complete from an earlier build (record and file of the right
/// size) are skipped, so an interrupted build resumes. `on_item` reports each item as it ends.
pub fn build(
    job: &BuildJob,
    cancel: &CancelToken,
    on_item: impl Fn(&BuildOutcome, usize) + Sync,
) -> Result<TrainingIndex, TrainingSetError> {
    let src_index_path = job.sim.join(dataset::INDEX_FILE);
    // Whether the cues already there are of this build's definition (the index of the last build says).
    let cues_current = dataset::read_json::<TrainingIndex>(&job.out.join(INDEX_FILE))
        .is_ok_and(|i| i.cues_version == Some(CUES_VERSION));
    let src: DatasetIndex = dataset::read_json(&src_index_path)?;
    if src.items.is_empty() {
        return Err(invalid(&src_index_path, "the simulated data set has no complete item"));
    }
    let [h, w] = job.atlas;
    if h == 0 || !HEIGHT.is_multiple_of(h) || HEIGHT / h != WIDTH / w || !WIDTH.is_multiple_of(w) {
        return Err(invalid(
            &job.out,
            format!("atlas {h}x{w} is not the {HEIGHT}x{WIDTH} atlas scaled down by a power of two"),
        ));
    }
    let known: Vec<String> = src.items.iter().map(|i| motion_stem(&i.key.motion)).collect();
    for v in &job.val_motions {
        if !known.contains(v) {
            return Err(invalid(
                &src_index_path,
                format!("validation motion `{v}` is not in the data set (its motions: {})", {
                    let mut k = known.clone();
                    k.sort();
                    k.dedup();
                    k.join(", ")
                }),
            ));
        }
    }
    let model = source_body(&src).map_err(|source| TrainingSetError::Body {
        path: src_index_path.clone(),
        source: Box::new(source),
    })?;
    let assets = BodyAssets::new(model);
    for d in ["items", "garments"] {
        let p = job.out.join(d);
        std::fs::create_dir_all(&p).map_err(io_err(&p, "create folder"))?;
    }
    // Garments: one encoder per template file, its image written once.
    let mut templates: Vec<String> = src.items.iter().map(|i| i.template.clone()).collect();
    templates.sort();
    templates.dedup();
    let mut encoders = Vec::new();
    let mut garments = Vec::new();
    for t in &templates {
        let path = job.sim.join(t);
        let ge = GarmentEncoder::new(&assets, &path, job.atlas)?;
        let image = format!("garments/{}.img", ge.name);
        let mut bytes = Vec::with_capacity((ge.template.len() + ge.mask.len()) * 4);
        for v in ge.template.iter().chain(&ge.mask) {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        write_atomic(&job.out.join(&image), &bytes)?;
        garments.push(GarmentEntry {
            name: ge.name.clone(),
            template: ge.template_path.clone(),
            image,
            pixels: ge.mask.iter().filter(|&&m| m > 0.5).count(),
        });
        encoders.push(ge);
    }
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, Result<TrainingItem, TrainingSetError>)>> = Mutex::new(Vec::new());
    let build_item = |rec: &ItemRecord| -> Result<BuildOutcome, TrainingSetError> {
        let g = templates.iter().position(|t| *t == rec.template).expect("listed above");
        let ge = &encoders[g];
        let motion = motion_stem(&rec.key.motion);
        let file = format!("items/{}.img", rec.id);
        let path = job.out.join(&file);
        let record_path = job.out.join(format!("items/{}.json", rec.id));
        let split = split_of(&motion, &job.val_motions);
        let motion_path = Path::new(&rec.key.motion);
        let read = || -> Result<_, TrainingSetError> {
            let m = read_motion(motion_path).map_err(|e| invalid(motion_path, e.to_string()))?;
            let retarget = Retargeter::new(&assets.model, &[], &m).map_err(|e| invalid(motion_path, e.to_string()))?;
            Ok((m, retarget))
        };
        let cues_path = job.out.join(cues_file(&rec.id));
        let write_cues = |m: &Motion, retarget: &Retargeter| {
            let fps = standard_rate(m.fps as f64);
            let bytes: Vec<u8> = (0..rec.frames)
                .flat_map(|k| motion_cues(|f| retarget.pose(m, f), rec.first_frame + k, fps))
                .flat_map(f32::to_le_bytes)
                .collect();
            write_atomic(&cues_path, &bytes)
        };
        if let Ok(item) = dataset::read_json::<TrainingItem>(&record_path)
            && item.frames == rec.frames
            && item.split == split
            && std::fs::metadata(&path).is_ok_and(|m| m.len() as usize == rec.frames * frame_bytes(h * w))
        {
            // A set built before the cues, or with cues of another definition: only they are made (a
            // fraction of a second an item).
            if !cues_current || !std::fs::metadata(&cues_path).is_ok_and(|m| m.len() as usize == rec.frames * CUES * 4)
            {
                let (m, retarget) = read()?;
                write_cues(&m, &retarget)?;
            }
            return Ok(BuildOutcome::Skipped(item));
        }
        let (m, retarget) = read()?;
        write_cues(&m, &retarget)?;
        let cache_path = job.sim.join(&rec.output);
        let cache = read_pc2(&cache_path).map_err(|e| invalid(&cache_path, e.to_string()))?;
        if cache.frames.len() != rec.frames || cache.num_points != ge.loaded.garment.num_vertices() {
            return Err(invalid(
                &cache_path,
                format!(
                    "{} frames of {} points; the record says {} frames of the garment's {} vertices",
                    cache.frames.len(),
                    cache.num_points,
                    rec.frames,
                    ge.loaded.garment.num_vertices()
                ),
            ));
        }
        let mut bytes = Vec::with_capacity(rec.frames * frame_bytes(h * w));
        let (mut residual, mut f16_err) = (0.0f32, 0.0f32);
        for (k, frame) in cache.frames.iter().enumerate() {
            if cancel.is_cancelled() {
                return Err(TrainingSetError::Cancelled);
            }
            let posed: Vec<Vec3> = frame.iter().map(|p| Vec3::from_array(*p)).collect();
            if let Some(i) = posed.iter().position(|p| !p.is_finite()) {
                return Err(invalid(&cache_path, format!("frame {k}: vertex {i} is not finite")));
            }
            let pose = retarget.pose(&m, rec.first_frame + k);
            let fi = encode_frame(&assets.model, ge, &pose, &posed, job.atlas);
            residual = residual.max(fi.residual);
            for v in &fi.target {
                let hv = f16::from_f32(*v);
                f16_err = f16_err.max((hv.to_f32() - v).abs());
                bytes.extend_from_slice(&hv.to_le_bytes());
            }
            // Unit normals: float16's step below 1 is 2⁻¹¹, an angle of 0.03°; the contact offsets
            // are centimetres like the target's, the contact normals about unit.
            for v in fi.normals.iter().chain(&fi.contact_offset).chain(&fi.contact_normal) {
                bytes.extend_from_slice(&f16::from_f32(*v).to_le_bytes());
            }
            for v in &fi.body {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        write_atomic(&path, &bytes)?;
        let item = TrainingItem {
            id: rec.id.clone(),
            motion,
            garment: g,
            fabric: rec.key.fabric.clone(),
            split,
            frames: rec.frames,
            file,
            unpose_residual_mm: residual * 1000.0,
            f16_error_mm: f16_err * 1000.0,
        };
        dataset::write_json_atomic(&record_path, &item)?;
        Ok(BuildOutcome::Built(item))
    };
    std::thread::scope(|s| {
        for _ in 0..job.jobs.max(1).min(src.items.len()) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(rec) = src.items.get(i) else { return };
                    if cancel.is_cancelled() {
                        return;
                    }
                    let r = build_item(rec);
                    let k = done.fetch_add(1, Ordering::Relaxed) + 1;
                    if let Ok(o) = &r {
                        on_item(o, k);
                    }
                    let r = r.map(|o| match o {
                        BuildOutcome::Built(t) | BuildOutcome::Skipped(t) => t,
                    });
                    results.lock().expect("results lock").push((i, r));
                }
            });
        }
    });
    if cancel.is_cancelled() {
        return Err(TrainingSetError::Cancelled);
    }
    let mut results = results.into_inner().expect("results lock");
    results.sort_by_key(|(i, _)| *i);
    let mut items = Vec::new();
    for (_, r) in results {
        items.push(r?);
    }
    let index = TrainingIndex {
        format: FORMAT.into(),
        version: VERSION,
        source: job.sim.clone(),
        atlas: job.atlas,
        target: drape_model::config::UvTarget::TemplateOffset,
        val_motions: job.val_motions.clone(),
        garments,
        items,
        cues_version: Some(CUES_VERSION),
    };
    dataset::write_json_atomic(&job.out.join(INDEX_FILE), &index)?;
    Ok(index)
}

/// One frame in memory: offsets, normals and contact planes as float16, the body as float32.
struct StoredFrame {
    garment: usize,
    /// `[12, H, W]`: target, normals, contact offset, contact normal.
    half: Vec<f16>,
    /// `[3, H, W]`.
    body: Vec<f32>,
    /// `[CUES]`; empty when the set has no cue files.
    cues: Vec<f32>,
}

/// A split of a training set, read into memory.
pub struct TrainingSet {
    pub index: TrainingIndex,
    /// Per garment: template `[3, H, W]` and mask `[H, W]`.
    garments: Vec<GarmentImages>,
    frames: Vec<StoredFrame>,
    /// Every item has its motion cues (a set built before them has none).
    pub has_cues: bool,
}

struct GarmentImages {
    template: Vec<f32>,
    mask: Vec<f32>,
}

/// Floats per pixel of a garment image: template 3, mask 1.
const GARMENT_CHANNELS: usize = 4;

/// A batch of frames as flat channel-first arrays (`B` frames each).
pub struct FlatBatch {
    pub batch: usize,
    pub hw: [usize; 2],
    /// `[B, 3, H, W]` each.
    pub target: Vec<f32>,
    pub template: Vec<f32>,
    pub body: Vec<f32>,
    pub normals: Vec<f32>,
    /// `[B, 1, H, W]`.
    pub mask: Vec<f32>,
    /// The body contact planes of each pixel (point, absolute in canonical m, and normal;
    /// `FrameImages::contact_offset`) `[B, 3, H, W]` each.
    pub contact_point: Vec<f32>,
    pub contact_normal: Vec<f32>,
    /// `[B, CUES]` motion cues; empty when the set has none.
    pub motion: Vec<f32>,
}

impl TrainingSet {
    /// Reads every frame of `split` (and of the garments they use) into memory.
    pub fn open(dir: &Path, split: Split) -> Result<TrainingSet, TrainingSetError> {
        Self::open_subset(dir, split, &[], &[])
    }

    /// As [`open`](Self::open), less the items of the motions `skip` names (a stem takes its
    /// `_mirror` with it, as the split does) and, when `garments` is not empty, of every garment it
    /// does not name. A motion or garment that is not in the set is an error naming those that are,
    /// so a typo does not train on everything.
    pub fn open_subset(
        dir: &Path,
        split: Split,
        skip: &[String],
        garments: &[String],
    ) -> Result<TrainingSet, TrainingSetError> {
        let mut index = TrainingIndex::read(dir)?;
        let unknown = |what: &str, bad: &str, have: Vec<&str>| {
            invalid(
                &dir.join(INDEX_FILE),
                format!("no {what} {bad}; the set has {}", have.join(", ")),
            )
        };
        let stems: std::collections::BTreeSet<&str> = index.items.iter().map(|i| i.motion.as_str()).collect();
        if let Some(bad) = skip.iter().find(|s| !stems.contains(s.as_str())) {
            return Err(unknown("motion to skip:", bad, stems.into_iter().collect()));
        }
        let names: Vec<&str> = index.garments.iter().map(|g| g.name.as_str()).collect();
        if let Some(bad) = garments.iter().find(|g| !names.contains(&g.as_str())) {
            return Err(unknown("garment", bad, names));
        }
        let kept: Vec<bool> = names
            .iter()
            .map(|n| garments.is_empty() || garments.iter().any(|g| g == n))
            .collect();
        let skipped = |m: &str| skip.iter().any(|s| m == s || original_motion(m) == s.as_str());
        index.items.retain(|i| !skipped(&i.motion) && kept[i.garment]);
        let [h, w] = index.atlas;
        let hw = h * w;
        let mut garments = Vec::new();
        for g in &index.garments {
            let path = dir.join(&g.image);
            let bytes = std::fs::read(&path).map_err(io_err(&path, "read"))?;
            let want = hw * GARMENT_CHANNELS * 4;
            if bytes.len() != want {
                return Err(invalid(&path, format!("{} bytes, expected {want}", bytes.len())));
            }
            let v = f32s_le(&bytes);
            garments.push(GarmentImages {
                template: v[..3 * hw].to_vec(),
                mask: v[3 * hw..].to_vec(),
            });
        }
        let mut frames = Vec::new();
        let items: Vec<&TrainingItem> = index.items.iter().filter(|i| i.split == split).collect();
        // Cues of another definition are none (the build remakes them).
        let has_cues =
            index.cues_version == Some(CUES_VERSION) && items.iter().all(|i| dir.join(cues_file(&i.id)).exists());
        for item in items {
            let cues = if has_cues {
                let path = dir.join(cues_file(&item.id));
                let bytes = std::fs::read(&path).map_err(io_err(&path, "read"))?;
                if bytes.len() != item.frames * CUES * 4 {
                    return Err(invalid(
                        &path,
                        format!("{} bytes, expected {} frames of {CUES} f32", bytes.len(), item.frames),
                    ));
                }
                let v = f32s_le(&bytes);
                if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                    return Err(invalid(
                        &path,
                        format!("frame {}: cue {} is not finite", i / CUES, i % CUES),
                    ));
                }
                v
            } else {
                Vec::new()
            };
            let mut cues = cues.chunks(CUES);
            let path = dir.join(&item.file);
            let bytes = std::fs::read(&path).map_err(io_err(&path, "read"))?;
            let fb = frame_bytes(hw);
            if bytes.len() != item.frames * fb {
                return Err(invalid(
                    &path,
                    format!("{} bytes, expected {} frames of {fb}", bytes.len(), item.frames),
                ));
            }
            for fr in bytes.chunks_exact(fb) {
                let (a, b) = fr.split_at(HALF_CHANNELS * hw * 2);
                let half: Vec<f16> = a.chunks_exact(2).map(|x| f16::from_le_bytes([x[0], x[1]])).collect();
                let body = f32s_le(b);
                frames.push(StoredFrame {
                    garment: item.garment,
                    half,
                    body,
                    cues: cues.next().map(<[f32]>::to_vec).unwrap_or_default(),
                });
            }
        }
        if frames.is_empty() {
            return Err(invalid(&dir.join(INDEX_FILE), format!("no {split:?} frames")));
        }
        Ok(TrainingSet {
            index,
            garments,
            frames,
            has_cues,
        })
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The frames `picks` as one batch.
    pub fn batch(&self, picks: &[usize]) -> FlatBatch {
        let [h, w] = self.index.atlas;
        let hw = h * w;
        let b = picks.len();
        let mut out = FlatBatch {
            batch: b,
            hw: [h, w],
            target: Vec::with_capacity(b * 3 * hw),
            template: Vec::with_capacity(b * 3 * hw),
            body: Vec::with_capacity(b * 3 * hw),
            normals: Vec::with_capacity(b * 3 * hw),
            mask: Vec::with_capacity(b * hw),
            contact_point: Vec::with_capacity(b * 3 * hw),
            contact_normal: Vec::with_capacity(b * 3 * hw),
            motion: Vec::with_capacity(b * CUES),
        };
        for &i in picks {
            let f = &self.frames[i];
            let g = &self.garments[f.garment];
            out.target.extend(f.half[..3 * hw].iter().map(|v| v.to_f32()));
            out.normals.extend(f.half[3 * hw..6 * hw].iter().map(|v| v.to_f32()));
            let offset = &f.half[6 * hw..9 * hw];
            out.contact_point
                .extend(offset.iter().zip(&g.template).map(|(o, t)| o.to_f32() + t));
            out.contact_normal.extend(f.half[9 * hw..].iter().map(|v| v.to_f32()));
            out.body.extend_from_slice(&f.body);
            out.template.extend_from_slice(&g.template);
            out.mask.extend_from_slice(&g.mask);
            out.motion.extend_from_slice(&f.cues);
        }
        out
    }
}

/// The frame order of epoch `epoch`: a seeded shuffle (Fisher–Yates on SplitMix64), so the order of
/// any step is known from the seed and the step alone (a resumed run sees the same batches).
pub fn epoch_order(len: usize, seed: u64, epoch: usize) -> Vec<usize> {
    let mut rng = drape_model::noise::SplitMix64::new(seed ^ (epoch as u64).wrapping_mul(0xA24B_AED4_963E_E407));
    let mut order: Vec<usize> = (0..len).collect();
    for i in (1..len).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        order.swap(i, j);
    }
    order
}

/// The frames of training step `step` at batch size `batch` (epochs of `len` frames, the last
/// partial batch of an epoch dropped).
pub fn step_picks(len: usize, batch: usize, seed: u64, step: usize) -> Vec<usize> {
    let per_epoch = (len / batch).max(1);
    let (epoch, k) = (step / per_epoch, step % per_epoch);
    let order = epoch_order(len, seed, epoch);
    (0..batch).map(|j| order[(k * batch + j) % len]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mirror_goes_with_its_original() {
        let val = vec!["walk".to_string()];
        assert_eq!(split_of("walk", &val), Split::Val);
        assert_eq!(split_of("walk_mirror", &val), Split::Val);
        assert_eq!(split_of("walker", &val), Split::Train);
        assert_eq!(split_of("run_mirror", &val), Split::Train);
    }

    #[test]
    fn a_perturbed_variant_goes_with_its_original() {
        let val = vec!["walk".to_string()];
        assert_eq!(split_of("walk_p1", &val), Split::Val);
        assert_eq!(split_of("walk_mirror_p12", &val), Split::Val);
        assert_eq!(split_of("run_p1", &val), Split::Train);
        // Not a variant suffix: `_p` without digits, or digits elsewhere.
        assert_eq!(original_motion("walk_p"), "walk_p");
        assert_eq!(original_motion("walk_pa1"), "walk_pa1");
        assert_eq!(original_motion("jump_p2_mirror"), "jump_p2");
        assert_eq!(split_of("walk_punch", &val), Split::Train);
    }

    #[test]
    fn an_epoch_visits_every_frame_once_and_orders_differ_by_epoch() {
        let a = epoch_order(50, 7, 0);
        let mut s = a.clone();
        s.sort();
        assert_eq!(s, (0..50).collect::<Vec<_>>());
        assert_ne!(a, epoch_order(50, 7, 1));
        assert_eq!(a, epoch_order(50, 7, 0));
        // Steps 0..12 of batch 4 over 50 frames: the first 48 of epoch 0, then epoch 1 begins.
        let picks: Vec<usize> = (0..12).flat_map(|s| step_picks(50, 4, 7, s)).collect();
        assert_eq!(picks, a[..48].to_vec());
        assert_eq!(step_picks(50, 4, 7, 12), epoch_order(50, 7, 1)[..4].to_vec());
    }
}
