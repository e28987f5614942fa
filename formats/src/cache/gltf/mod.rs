//! glTF 2.0 binary (.glb) animation caches, for previews and short clips.
//!
//! * Garment (and any other point-animated mesh): the mesh at frame 0 plus one morph target per frame
//!   (displacement from frame 0 of POSITION, and NORMAL when given), and a `weights` animation with STEP
//!   interpolation that switches target f fully on at frame f. Targets that move few vertices are stored
//!   as sparse accessors, and so is the weights output (a frames × frames matrix with one 1 per row).
//! * Body: a skinned mesh (JOINTS_0/WEIGHTS_0, inverse bind matrices) bound to a generic joint hierarchy,
//!   animated by per-frame local translation/rotation/scale (LINEAR).
//!
//! glTF has no per-vertex velocity attribute: `MeshFrame::velocities` are validated and not stored.
//! Face-varying UVs are split into glTF vertices (one per distinct point/UV pair). Units: metres, Y up,
//! seconds (frame f at f / fps). Streaming: vertex data goes to a spool file as frames arrive; the JSON
//! grows by a few accessor records per frame (a GLB must list them all), which is why GLB is meant for
//! previews and short clips, and USD with value clips for long sequences.
//!
//! Khronos glTF-Validator 2.0.0-dev.3.10 (tests/cache_gltf.rs): 0 errors, 0 warnings. Meshes with UVs
//! get one shared material, a small embedded UV checker texture that samples TEXCOORD_0 (so the
//! layout shows in a viewer and no UV set is unused); pipelines assign their own materials.

mod glb;

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use super::error::{CacheError, CacheResult};
use super::mesh::CacheMeta;
use super::mesh::{AnimatedMeshWriter, MeshDesc, MeshFrame, MeshTopology, UvSet, check_identifier, validate_frames};
use crate::atomic::temp_name;
use glb::{ARRAY_BUFFER, BinSpool, ELEMENT_ARRAY_BUFFER, FLOAT, UNSIGNED_INT, UNSIGNED_SHORT, min_max};

/// A 128 × 128 PNG of 16 × 16 squares in two greys with a red and a green edge (v grows away from the
/// red one, u toward the green one), so a viewer shows the UV layout's scale, stretch and orientation.
fn checker_png() -> Result<Vec<u8>, String> {
    const N: usize = 128;
    let mut rgb = Vec::with_capacity(N * N * 3); // [N, N, 3]
    for y in 0..N {
        for x in 0..N {
            // Row 0 of a PNG is the top, which glTF's v = 0 samples.
            rgb.extend_from_slice(&if y >= N - 3 {
                [200, 60, 60]
            } else if x >= N - 3 {
                [60, 170, 60]
            } else if ((x / 8) + (y / 8)) % 2 == 0 {
                [225, 225, 225]
            } else {
                [150, 150, 160]
            });
        }
    }
    let mut out = Vec::new();
    crate::image::png::encode_rgb8(&mut out, N, N, &rgb).map_err(|e| e.to_string())?;
    Ok(out)
}

/// Most frames a morph-target GLB takes: the weights matrix is frames² elements.
pub const MAX_MORPH_FRAMES: usize = 65_535;

/// A joint's local transform: translation (metres), unit quaternion `[x, y, z, w]`, scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trs {
    pub translation: [f32; 3],
    pub rotation: [f32; 4],
    pub scale: [f32; 3],
}

impl Trs {
    pub const IDENTITY: Trs = Trs {
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
        scale: [1.0; 3],
    };
}

/// A generic joint hierarchy.
#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    /// `[J]` identifiers.
    pub joint_names: Vec<String>,
    /// `[J]` parent joint index, always smaller than the joint's own (roots: `None`).
    pub parents: Vec<Option<usize>>,
    /// `[J]` inverse bind matrices, column-major 4×4 (glTF's layout), bottom row 0 0 0 1.
    pub inverse_bind: Vec<[f32; 16]>,
    /// `[J]` rest local transforms (the nodes' own TRS).
    pub rest: Vec<Trs>,
}

/// A mesh deformed by a skeleton (the body).
#[derive(Clone, Debug, PartialEq)]
pub struct SkinnedMeshDesc {
    pub name: String,
    pub topology: MeshTopology,
    /// `[num_points][3]` bind-pose points, metres.
    pub bind_points: Vec<[f32; 3]>,
    /// `[num_points][3]` bind-pose unit normals.
    pub bind_normals: Option<Vec<[f32; 3]>>,
    /// `[num_points][4]` joint indices; slots with zero weight are written as joint 0 (glTF rule).
    pub joints: Vec<[u16; 4]>,
    /// `[num_points][4]` weights summing to 1.
    pub weights: Vec<[f32; 4]>,
    pub skeleton: Skeleton,
}

/// What a GLB cache holds.
#[derive(Clone, Debug, PartialEq)]
pub struct GltfCacheDesc {
    /// `root_name`, `fps`, `start_frame` (kept in `asset.extras`), and the morph-animated meshes.
    pub meta: CacheMeta,
    pub skinned: Option<SkinnedMeshDesc>,
}

/// Triangulation and the split of points into glTF vertices.
struct VertexLayout {
    /// glTF vertex -> source point.
    source: Vec<u32>,
    /// `[3 * triangles]` glTF vertex indices (faces fanned from their first corner).
    triangles: Vec<u32>,
    /// Per glTF vertex UV, flipped to glTF's top-left origin (v' = 1 - v).
    uvs: Option<Vec<[f32; 2]>>,
}

impl VertexLayout {
    fn new(t: &MeshTopology) -> Self {
        let mut source = Vec::new();
        let mut uvs = Vec::new();
        let corner_vertex: Vec<u32> = match &t.uvs {
            Some(UvSet::FaceVarying { values, indices }) => {
                let mut seen: HashMap<(u32, u32), u32> = HashMap::new();
                t.face_vertex_indices
                    .iter()
                    .zip(indices)
                    .map(|(&p, &u)| {
                        *seen.entry((p, u)).or_insert_with(|| {
                            source.push(p);
                            let [a, b] = values[u as usize];
                            uvs.push([a, 1.0 - b]);
                            source.len() as u32 - 1
                        })
                    })
                    .collect()
            }
            other => {
                source = (0..t.num_points as u32).collect();
                if let Some(UvSet::Vertex(v)) = other {
                    uvs = v.iter().map(|&[a, b]| [a, 1.0 - b]).collect();
                }
                t.face_vertex_indices.clone()
            }
        };
        let mut triangles = Vec::new();
        let mut c = 0;
        for &n in &t.face_vertex_counts {
            for k in 1..n as usize - 1 {
                triangles.extend([corner_vertex[c], corner_vertex[c + k], corner_vertex[c + k + 1]]);
            }
            c += n as usize;
        }
        VertexLayout {
            source,
            triangles,
            uvs: (!uvs.is_empty()).then_some(uvs),
        }
    }

    fn gather(&self, v: &[[f32; 3]]) -> Vec<[f32; 3]> {
        self.source.iter().map(|&s| v[s as usize]).collect()
    }
}

struct MorphMesh {
    layout: VertexLayout,
    has_normals: bool,
    /// Frame-0 values per glTF vertex, the base the targets displace.
    base: Vec<[f32; 3]>,
    base_normals: Vec<[f32; 3]>,
    /// Static accessors (indices, uv) and, after frame 0, the base attributes.
    attributes: Value,
    indices: usize,
    targets: Vec<Value>,
}

/// Writes a GLB cache frame by frame.
pub struct GltfCacheWriter {
    path: PathBuf,
    desc: GltfCacheDesc,
    bin: BinSpool,
    morph: Vec<MorphMesh>,
    /// Skinned mesh: node JSON pieces ready at create; pose spool (`[frames][J]` × 10 f32).
    skin_mesh: Option<Value>,
    pose_spool: Option<PoseSpool>,
    frames: usize,
    /// Frame at which a write failed (only `abort` is left).
    failed: Option<u64>,
    scratch: Vec<[f32; 3]>,
}

impl GltfCacheWriter {
    pub fn create(path: &Path, desc: &GltfCacheDesc) -> CacheResult<Self> {
        if crate::cache::lower_extension(path).as_deref() != Some("glb") {
            return Err(CacheError::invalid(
                path,
                "extension",
                "the glTF cache writer writes .glb",
            ));
        }
        if desc.meta.meshes.is_empty() && desc.skinned.is_none() {
            return Err(CacheError::invalid(path, "meshes", "nothing to write"));
        }
        let meta = desc.meta.clone();
        if meta.meshes.is_empty() {
            // Validate root name / fps alone: CacheMeta::validate insists on a mesh.
            check_identifier(path, "root_name", &meta.root_name)?;
            if !(meta.fps.is_finite() && meta.fps > 0.0) {
                return Err(CacheError::invalid(
                    path,
                    "fps",
                    format!("must be positive, got {}", meta.fps),
                ));
            }
        } else {
            meta.validate(path)?;
        }
        let mut bin = BinSpool::create(path)?;
        let mut morph = Vec::new();
        for m in &meta.meshes {
            morph.push(morph_mesh(&mut bin, m)?);
        }
        let mut w = GltfCacheWriter {
            path: path.into(),
            desc: desc.clone(),
            bin,
            morph,
            skin_mesh: None,
            pose_spool: None,
            frames: 0,
            failed: None,
            scratch: Vec::new(),
        };
        if let Some(s) = &desc.skinned {
            w.skin_mesh = Some(w.skinned_mesh(s)?);
            let tmp = temp_name(path);
            let f = File::create(&tmp).map_err(|e| CacheError::io(path, "create pose spool", e))?;
            w.pose_spool = Some(PoseSpool {
                path: tmp,
                out: Some(BufWriter::new(f)),
            });
        }
        Ok(w)
    }

    /// For morph mesh `k`: glTF vertex -> source point (face-varying UVs split points at seams).
    pub fn vertex_source(&self, k: usize) -> &[u32] {
        &self.morph[k].layout.source
    }

    fn skinned_mesh(&mut self, s: &SkinnedMeshDesc) -> CacheResult<Value> {
        let p = self.path.clone();
        check_identifier(&p, "skinned mesh name", &s.name)?;
        s.topology.validate(&p, &s.name)?;
        let n = s.topology.num_points;
        let j = s.skeleton.joint_names.len();
        let bad = |field, msg: String| CacheError::invalid(&p, field, format!("mesh '{}': {msg}", s.name));
        let sk = &s.skeleton;
        if j == 0 || sk.parents.len() != j || sk.inverse_bind.len() != j || sk.rest.len() != j {
            return Err(bad(
                "skeleton",
                format!("{j} joints need as many parents, inverse binds and rest poses"),
            ));
        }
        if j > u16::MAX as usize {
            return Err(bad("skeleton", "more than 65535 joints".into()));
        }
        for (i, par) in sk.parents.iter().enumerate() {
            if par.is_some_and(|q| q >= i) {
                return Err(bad(
                    "skeleton.parents",
                    format!("joint {i}'s parent must come before it"),
                ));
            }
            check_identifier(&p, "joint name", &sk.joint_names[i])?;
            check_trs(&p, 0, &sk.joint_names[i], &sk.rest[i])?;
        }
        if s.bind_points.len() != n || s.joints.len() != n || s.weights.len() != n {
            return Err(bad(
                "bind_points",
                format!("points, joints and weights must have {n} entries"),
            ));
        }
        if s.bind_normals.as_ref().is_some_and(|v| v.len() != n) {
            return Err(bad("bind_normals", format!("must have {n} entries")));
        }
        let mut joints = s.joints.clone();
        for (i, (jt, wt)) in joints.iter_mut().zip(&s.weights).enumerate() {
            let sum: f32 = wt.iter().sum();
            if wt.iter().any(|w| !w.is_finite() || *w < 0.0) || (sum - 1.0).abs() > 1e-3 {
                return Err(bad(
                    "weights",
                    format!("point {i}: weights {wt:?} must be >= 0 and sum to 1"),
                ));
            }
            for k in 0..4 {
                if wt[k] == 0.0 {
                    jt[k] = 0;
                } else if jt[k] as usize >= j {
                    return Err(bad("joints", format!("point {i}: joint {} out of {j}", jt[k])));
                } else if (0..k).any(|q| wt[q] != 0.0 && jt[q] == jt[k]) {
                    return Err(bad("joints", format!("point {i}: joint {} used twice", jt[k])));
                }
            }
        }
        let layout = VertexLayout::new(&s.topology);
        let mut attributes = json!({});
        attributes["POSITION"] =
            json!(
                self.bin
                    .floats(&layout.gather(&s.bind_points), "VEC3", Some(ARRAY_BUFFER), true)?
            );
        if let Some(nm) = &s.bind_normals {
            attributes["NORMAL"] = json!(self.bin.floats(&layout.gather(nm), "VEC3", Some(ARRAY_BUFFER), false)?);
        }
        if let Some(uv) = &layout.uvs {
            attributes["TEXCOORD_0"] = json!(self.bin.floats(uv, "VEC2", Some(ARRAY_BUFFER), false)?);
        }
        let jv: Vec<[u16; 4]> = layout.source.iter().map(|&q| joints[q as usize]).collect();
        let view = self.bin.view(bytemuck::cast_slice(&jv), Some(ARRAY_BUFFER))?;
        attributes["JOINTS_0"] = json!(self.bin.accessor(json!({
            "bufferView": view, "componentType": UNSIGNED_SHORT, "count": jv.len(), "type": "VEC4"})));
        let wv: Vec<[f32; 4]> = layout.source.iter().map(|&q| s.weights[q as usize]).collect();
        attributes["WEIGHTS_0"] = json!(self.bin.floats(&wv, "VEC4", Some(ARRAY_BUFFER), false)?);
        let ix = self.index_accessor(&layout.triangles)?;
        let ibm = self.bin.floats(&sk.inverse_bind, "MAT4", None, false)?;
        Ok(json!({"attributes": attributes, "indices": ix, "ibm": ibm}))
    }

    fn index_accessor(&mut self, tris: &[u32]) -> CacheResult<usize> {
        let view = self.bin.view(bytemuck::cast_slice(tris), Some(ELEMENT_ARRAY_BUFFER))?;
        Ok(self.bin.accessor(
            json!({"bufferView": view, "componentType": UNSIGNED_INT, "count": tris.len(), "type": "SCALAR"}),
        ))
    }

    /// Appends a frame: one `MeshFrame` per morph mesh, and the body's `[J]` local pose if it has one.
    pub fn write_posed_frame(&mut self, frames: &[MeshFrame<'_>], pose: Option<&[Trs]>) -> CacheResult<()> {
        if let Some(f) = self.failed {
            return Err(CacheError::failed_earlier(&self.path, f));
        }
        let r = self.write_checked_frame(frames, pose);
        // Input errors are caught before anything is written; an I/O error leaves the spools unknown.
        if matches!(r, Err(CacheError::Io { .. } | CacheError::FrameIo { .. })) {
            self.failed = Some(self.frames as u64);
        }
        r
    }

    fn write_checked_frame(&mut self, frames: &[MeshFrame<'_>], pose: Option<&[Trs]>) -> CacheResult<()> {
        let f = self.frames as u64;
        if !self.desc.meta.meshes.is_empty() {
            validate_frames(&self.path, f, &self.desc.meta, frames)?;
        } else if !frames.is_empty() {
            return Err(CacheError::Shape {
                path: self.path.clone(),
                frame: f,
                mesh: "*".into(),
                field: "meshes",
                expected: 0,
                got: frames.len(),
            });
        }
        if self.frames >= MAX_MORPH_FRAMES && !self.morph.is_empty() {
            return Err(CacheError::invalid(
                &self.path,
                "frames",
                format!("a morph-target GLB holds at most {MAX_MORPH_FRAMES} frames; use USD clips or PC2"),
            ));
        }
        if let Some(s) = &self.desc.skinned {
            let j = s.skeleton.joint_names.len();
            let pose = pose.ok_or_else(|| CacheError::Shape {
                path: self.path.clone(),
                frame: f,
                mesh: s.name.clone(),
                field: "pose",
                expected: j,
                got: 0,
            })?;
            if pose.len() != j {
                let (path, mesh) = (self.path.clone(), s.name.clone());
                return Err(CacheError::Shape {
                    path,
                    frame: f,
                    mesh,
                    field: "pose",
                    expected: j,
                    got: pose.len(),
                });
            }
            for (t, name) in pose.iter().zip(&s.skeleton.joint_names) {
                check_trs(&self.path, f, name, t)?;
            }
            let out = self
                .pose_spool
                .as_mut()
                .and_then(|s| s.out.as_mut())
                .expect("pose spool open");
            for t in pose {
                let q = normalized(t.rotation);
                let vals = [
                    t.translation[0],
                    t.translation[1],
                    t.translation[2],
                    q[0],
                    q[1],
                    q[2],
                    q[3],
                ];
                let r = out
                    .write_all(bytemuck::cast_slice(&vals))
                    .and_then(|_| out.write_all(bytemuck::cast_slice(&t.scale)));
                r.map_err(|e| CacheError::io(&self.path, "write pose spool", e).at_frame(f, "pose"))?;
            }
        } else if pose.is_some() {
            return Err(CacheError::invalid(
                &self.path,
                "pose",
                "this cache has no skinned mesh",
            ));
        }
        for (k, fr) in frames.iter().enumerate() {
            self.morph_frame(k, fr).map_err(|e| e.at_frame(f, "points"))?;
        }
        self.frames += 1;
        Ok(())
    }

    fn morph_frame(&mut self, k: usize, fr: &MeshFrame<'_>) -> CacheResult<()> {
        let m = &mut self.morph[k];
        if self.frames == 0 {
            m.base = m.layout.gather(fr.points);
            m.attributes["POSITION"] = json!(self.bin.floats(&m.base, "VEC3", Some(ARRAY_BUFFER), true)?);
            if let Some(nm) = fr.normals {
                m.base_normals = m.layout.gather(nm);
                m.attributes["NORMAL"] = json!(self.bin.floats(&m.base_normals, "VEC3", Some(ARRAY_BUFFER), false)?);
            }
        }
        let mut target = json!({});
        self.scratch.clear();
        self.scratch.extend(
            m.layout
                .source
                .iter()
                .zip(&m.base)
                .map(|(&s, b)| sub(fr.points[s as usize], *b)),
        );
        target["POSITION"] = json!(displacement(&mut self.bin, &self.scratch, true)?);
        if let (true, Some(nm)) = (m.has_normals, fr.normals) {
            self.scratch.clear();
            self.scratch.extend(
                m.layout
                    .source
                    .iter()
                    .zip(&m.base_normals)
                    .map(|(&s, b)| sub(nm[s as usize], *b)),
            );
            target["NORMAL"] = json!(displacement(&mut self.bin, &self.scratch, false)?);
        }
        m.targets.push(target);
        Ok(())
    }

    fn finish_inner(mut self) -> CacheResult<PathBuf> {
        if let Some(f) = self.failed {
            return Err(CacheError::failed_earlier(&self.path, f));
        }
        let path = self.path.clone();
        let nf = self.frames;
        if nf == 0 {
            return Err(CacheError::invalid(&path, "frames", "no frame was written"));
        }
        let meta = self.desc.meta.clone();
        let times: Vec<[f32; 1]> = (0..nf).map(|f| [(f as f64 / meta.fps) as f32]).collect();
        let input = self.bin.floats(&times, "SCALAR", None, true)?;
        let (mut nodes, mut meshes, mut samplers, mut channels, mut scene) = (vec![], vec![], vec![], vec![], vec![]);
        let morph = std::mem::take(&mut self.morph);
        for (m, d) in morph.into_iter().zip(&meta.meshes) {
            let weights = self.weights_output(nf)?;
            let prim = json!({"attributes": m.attributes, "indices": m.indices, "mode": 4, "targets": m.targets});
            meshes.push(json!({"name": d.name, "primitives": [prim], "weights": vec![0.0; nf]}));
            nodes.push(json!({"name": d.name, "mesh": meshes.len() - 1}));
            scene.push(nodes.len() - 1);
            samplers.push(json!({"input": input, "output": weights, "interpolation": "STEP"}));
            channels
                .push(json!({"sampler": samplers.len() - 1, "target": {"node": nodes.len() - 1, "path": "weights"}}));
        }
        let mut skins = vec![];
        if let (Some(s), Some(sm)) = (self.desc.skinned.clone(), self.skin_mesh.take()) {
            let sk = &s.skeleton;
            let j0 = nodes.len() + 1; // joint nodes follow the skinned mesh node
            let prim = json!({"attributes": sm["attributes"], "indices": sm["indices"], "mode": 4});
            meshes.push(json!({"name": s.name, "primitives": [prim]}));
            nodes.push(json!({"name": s.name, "mesh": meshes.len() - 1, "skin": 0}));
            scene.push(nodes.len() - 1);
            for (i, name) in sk.joint_names.iter().enumerate() {
                let r = &sk.rest[i];
                let children: Vec<usize> = (0..sk.joint_names.len())
                    .filter(|&c| sk.parents[c] == Some(i))
                    .map(|c| j0 + c)
                    .collect();
                let mut n = json!({"name": name, "translation": r.translation, "rotation": normalized(r.rotation), "scale": r.scale});
                if !children.is_empty() {
                    n["children"] = json!(children);
                }
                nodes.push(n);
                if sk.parents[i].is_none() {
                    scene.push(j0 + i);
                }
            }
            let root = (0..sk.joint_names.len())
                .find(|&i| sk.parents[i].is_none())
                .expect("a root joint");
            skins.push(json!({
                "joints": (0..sk.joint_names.len()).map(|i| j0 + i).collect::<Vec<_>>(),
                "inverseBindMatrices": sm["ibm"], "skeleton": j0 + root,
            }));
            self.pose_channels(j0, input, &mut samplers, &mut channels)?;
        }
        let mut doc = json!({
            "asset": {"version": "2.0", "generator": concat!("drape-formats ", env!("CARGO_PKG_VERSION")),
                      "extras": {"framesPerSecond": meta.fps, "startFrame": meta.start_frame, "units": "metres, Y up"}},
            "scene": 0,
            "scenes": [{"name": meta.root_name, "nodes": scene}],
            "nodes": nodes,
            "meshes": meshes,
            "animations": [{"name": format!("{}_animation", meta.root_name), "samplers": samplers, "channels": channels}],
        });
        if !skins.is_empty() {
            doc["skins"] = json!(skins);
        }
        if !meta.provenance.is_empty() {
            let p: serde_json::Map<String, Value> =
                meta.provenance.iter().map(|(k, v)| (k.clone(), json!(v))).collect();
            doc["asset"]["extras"]["drape"] = Value::Object(p);
        }
        self.uv_material(&mut doc)?;
        self.bin.finish(doc)
    }

    /// Give every primitive with TEXCOORD_0 a material that samples it: a small UV checker texture
    /// (embedded PNG), so a viewer shows the layout and the UVs are in use (the validator's
    /// UNUSED_OBJECT otherwise); pipelines replace it with their own materials.
    fn uv_material(&mut self, doc: &mut Value) -> CacheResult<()> {
        let Some(meshes) = doc["meshes"].as_array_mut() else {
            return Ok(());
        };
        let textured: Vec<&mut Value> = meshes
            .iter_mut()
            .flat_map(|m| m["primitives"].as_array_mut().into_iter().flatten())
            .filter(|p| p["attributes"].get("TEXCOORD_0").is_some())
            .collect();
        if textured.is_empty() {
            return Ok(());
        }
        for p in textured {
            p["material"] = json!(0);
        }
        let png = checker_png().map_err(|e| CacheError::invalid(&self.path, "uv checker", e))?;
        let view = self.bin.view(&png, None)?;
        doc["images"] = json!([{"name": "uv_checker", "bufferView": view, "mimeType": "image/png"}]);
        // 10497 REPEAT, 9729 LINEAR, 9987 LINEAR_MIPMAP_LINEAR.
        doc["samplers"] = json!([{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}]);
        doc["textures"] = json!([{"sampler": 0, "source": 0}]);
        doc["materials"] = json!([{
            "name": "uv_checker",
            "pbrMetallicRoughness": {"baseColorTexture": {"index": 0, "texCoord": 0},
                                     "metallicFactor": 0.0, "roughnessFactor": 1.0},
            "doubleSided": true
        }]);
        Ok(())
    }

    /// STEP weights for `nf` targets over `nf` keyframes: row f is the unit vector e_f.
    fn weights_output(&mut self, nf: usize) -> CacheResult<usize> {
        let count = nf * nf;
        if count * 4 <= nf * 8 {
            let mut dense = vec![[0.0f32]; count];
            for f in 0..nf {
                dense[f * nf + f] = [1.0];
            }
            return self.bin.floats(&dense, "SCALAR", None, false);
        }
        let idx: Vec<u32> = (0..nf).map(|f| (f * nf + f) as u32).collect();
        let iv = self.bin.view(bytemuck::cast_slice(&idx), None)?;
        let vv = self.bin.view(bytemuck::cast_slice(&vec![1.0f32; nf]), None)?;
        Ok(self.bin.accessor(json!({
            "componentType": FLOAT, "count": count, "type": "SCALAR",
            "sparse": {"count": nf, "indices": {"bufferView": iv, "componentType": UNSIGNED_INT}, "values": {"bufferView": vv}},
        })))
    }

    /// Transposes the frame-major pose spool into one output accessor per joint and path.
    fn pose_channels(
        &mut self,
        j0: usize,
        input: usize,
        samplers: &mut Vec<Value>,
        channels: &mut Vec<Value>,
    ) -> CacheResult<()> {
        // Dropping `spool` (on every return path) removes its file.
        let mut spool = self.pose_spool.take().expect("pose spool");
        let tmp = spool.path.clone();
        let path = self.path.clone();
        let io = |e| CacheError::io(&path, "read pose spool", e);
        let out = spool.out.take().expect("pose spool open");
        out.into_inner()
            .map_err(|e| CacheError::io(&path, "write pose spool", e.into_error()))?;
        let nj = self.desc.skinned.as_ref().map_or(0, |s| s.skeleton.joint_names.len());
        for j in 0..nj {
            let mut t = Vec::with_capacity(self.frames);
            let mut r = Vec::with_capacity(self.frames);
            let mut s = Vec::with_capacity(self.frames);
            let mut rd = BufReader::new(File::open(&tmp).map_err(io)?);
            let mut rec = [0u8; 40];
            for _f in 0..self.frames {
                for q in 0..nj {
                    rd.read_exact(&mut rec).map_err(io)?;
                    if q == j {
                        let v: [f32; 10] =
                            std::array::from_fn(|i| f32::from_le_bytes(rec[4 * i..4 * i + 4].try_into().unwrap()));
                        t.push([v[0], v[1], v[2]]);
                        r.push([v[3], v[4], v[5], v[6]]);
                        s.push([v[7], v[8], v[9]]);
                    }
                }
            }
            let outs = [
                ("translation", self.bin.floats(&t, "VEC3", None, false)?),
                ("rotation", self.bin.floats(&r, "VEC4", None, false)?),
                ("scale", self.bin.floats(&s, "VEC3", None, false)?),
            ];
            for (p, acc) in outs {
                samplers.push(json!({"input": input, "output": acc, "interpolation": "LINEAR"}));
                channels.push(json!({"sampler": samplers.len() - 1, "target": {"node": j0 + j, "path": p}}));
            }
        }
        drop(spool);
        Ok(())
    }
}

/// Frame-major `[frames][J][10]` f32 records (translation, rotation, scale) in a hidden temporary file,
/// transposed into per-joint channels at `finish`; removed when dropped.
struct PoseSpool {
    path: PathBuf,
    out: Option<BufWriter<File>>,
}

impl Drop for PoseSpool {
    fn drop(&mut self) {
        self.out.take();
        let _ = std::fs::remove_file(&self.path);
    }
}

fn morph_mesh(bin: &mut BinSpool, m: &MeshDesc) -> CacheResult<MorphMesh> {
    let layout = VertexLayout::new(&m.topology);
    let view = bin.view(bytemuck::cast_slice(&layout.triangles), Some(ELEMENT_ARRAY_BUFFER))?;
    let indices = bin.accessor(
        json!({"bufferView": view, "componentType": UNSIGNED_INT, "count": layout.triangles.len(), "type": "SCALAR"}),
    );
    let mut attributes = json!({});
    if let Some(uv) = &layout.uvs {
        attributes["TEXCOORD_0"] = json!(bin.floats(uv, "VEC2", Some(ARRAY_BUFFER), false)?);
    }
    Ok(MorphMesh {
        layout,
        has_normals: m.has_normals,
        base: Vec::new(),
        base_normals: Vec::new(),
        attributes,
        indices,
        targets: Vec::new(),
    })
}

/// A morph-target accessor for `[n][3]` displacements: sparse (when the moved vertices' index + value
/// take less than the dense array) or dense. All zero is a sparse accessor of one zero entry: glTF
/// allows an accessor with neither buffer view nor sparse (zeros), but strict readers (gltf-rs, so
/// drape's own motion reader) refuse it. `bounds`: POSITION targets need min/max.
fn displacement(bin: &mut BinSpool, d: &[[f32; 3]], bounds: bool) -> CacheResult<usize> {
    let n = d.len();
    let mut moved: Vec<u32> = (0..n as u32).filter(|&i| d[i as usize] != [0.0; 3]).collect();
    if moved.is_empty() && n > 0 {
        moved.push(0);
    }
    let mut a = if moved.len() * 16 < n * 12 || moved.len() == 1 {
        let vals: Vec<[f32; 3]> = moved.iter().map(|&i| d[i as usize]).collect();
        let iv = bin.view(bytemuck::cast_slice(&moved), None)?;
        let vv = bin.view(bytemuck::cast_slice(&vals), None)?;
        json!({"componentType": FLOAT, "count": n, "type": "VEC3",
               "sparse": {"count": moved.len(), "indices": {"bufferView": iv, "componentType": UNSIGNED_INT}, "values": {"bufferView": vv}}})
    } else {
        let v = bin.view(bytemuck::cast_slice(d), Some(ARRAY_BUFFER))?;
        json!({"bufferView": v, "componentType": FLOAT, "count": n, "type": "VEC3"})
    };
    if bounds {
        let (lo, hi) = min_max(d);
        a["min"] = json!(lo);
        a["max"] = json!(hi);
    }
    Ok(bin.accessor(a))
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn normalized(q: [f32; 4]) -> [f32; 4] {
    let n = q.iter().map(|x| x * x).sum::<f32>().sqrt();
    q.map(|x| x / n)
}

fn check_trs(path: &Path, frame: u64, joint: &str, t: &Trs) -> CacheResult<()> {
    let all = t.translation.iter().chain(&t.rotation).chain(&t.scale);
    if let Some((i, &v)) = all.enumerate().find(|(_, v)| !v.is_finite()) {
        let field = ["translation", "rotation", "scale"][if i < 3 {
            0
        } else if i < 7 {
            1
        } else {
            2
        }];
        return Err(CacheError::NonFinite {
            path: path.into(),
            frame,
            mesh: joint.into(),
            field,
            index: i,
            value: v,
        });
    }
    let n2: f32 = t.rotation.iter().map(|x| x * x).sum();
    if (n2.sqrt() - 1.0).abs() > 1e-3 {
        return Err(CacheError::invalid(
            path,
            "rotation",
            format!("frame {frame}, joint '{joint}': quaternion norm {}", n2.sqrt()),
        ));
    }
    Ok(())
}

impl AnimatedMeshWriter for GltfCacheWriter {
    fn write_frame(&mut self, frames: &[MeshFrame<'_>]) -> CacheResult<()> {
        self.write_posed_frame(frames, None)
    }

    fn finish(self: Box<Self>) -> CacheResult<Vec<PathBuf>> {
        Ok(vec![self.finish_inner()?])
    }

    fn abort(self: Box<Self>) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The checker, read back by the PNG decoder: 8-pixel squares alternating in both directions,
    /// the red edge at the bottom rows (v = 1) and the green one at the right columns (u = 1).
    #[test]
    fn the_uv_checker_alternates_its_squares_and_marks_two_edges() {
        let png = checker_png().unwrap();
        let img = crate::image::png::decode_rgb8(std::io::Cursor::new(png)).unwrap();
        assert_eq!((img.width, img.height), (128, 128));
        let (light, dark) = ([225, 225, 225], [150, 150, 160]);
        for (x, y, want) in [
            (0, 0, light),
            (8, 0, dark),
            (0, 8, dark),
            (8, 8, light),
            (16, 0, light),
            (23, 15, dark),
        ] {
            assert_eq!(img.pixel(x, y), want, "pixel ({x}, {y})");
        }
        assert_eq!(img.pixel(40, 127), [200, 60, 60], "the red edge is the last rows");
        assert_eq!(img.pixel(127, 40), [60, 170, 60], "the green edge is the last columns");
    }

    /// A non-finite TRS value is refused with the field it lies in and its index in the 10 values.
    #[test]
    fn a_non_finite_trs_value_names_its_field() {
        let good = Trs {
            translation: [0.0; 3],
            rotation: [0.0, 0.0, 0.0, 1.0],
            scale: [1.0; 3],
        };
        assert!(check_trs(Path::new("a.glb"), 3, "hip", &good).is_ok());
        for (i, field) in [
            (0, "translation"),
            (2, "translation"),
            (3, "rotation"),
            (6, "rotation"),
            (7, "scale"),
            (9, "scale"),
        ] {
            let mut t = good;
            let mut v: Vec<f32> = t
                .translation
                .iter()
                .chain(&t.rotation)
                .chain(&t.scale)
                .copied()
                .collect();
            v[i] = f32::NAN;
            t.translation.copy_from_slice(&v[..3]);
            t.rotation.copy_from_slice(&v[3..7]);
            t.scale.copy_from_slice(&v[7..]);
            match check_trs(Path::new("a.glb"), 3, "hip", &t) {
                Err(CacheError::NonFinite {
                    frame,
                    mesh,
                    field: f,
                    index,
                    ..
                }) => {
                    assert_eq!((frame, mesh.as_str(), f, index), (3, "hip", field, i), "value {i}");
                }
                other => panic!("value {i}: {other:?}"),
            }
        }
    }
}
