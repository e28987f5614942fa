//! The generic animated-mesh model every cache writer consumes. Formats know nothing of bodies or
//! networks (DESIGN.md §4): a sink hands them a fixed topology once and then one frame at a time.
//!
//! Units: metres, Y up, right-handed; time in frames at `CacheMeta::fps`.

use std::path::{Path, PathBuf};

use super::error::{CacheError, CacheResult};

/// Texture coordinates of a mesh.
#[derive(Clone, Debug, PartialEq)]
pub enum UvSet {
    /// One UV per point: `[num_points][2]`.
    Vertex(Vec<[f32; 2]>),
    /// Indexed per face corner, as seamed garments need: `values [n][2]`, `indices [num_corners]` into values.
    FaceVarying { values: Vec<[f32; 2]>, indices: Vec<u32> },
}

/// The fixed connectivity of one mesh, authored once per cache.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshTopology {
    /// Number of points every frame must carry.
    pub num_points: usize,
    /// `[num_faces]`, each >= 3.
    pub face_vertex_counts: Vec<u32>,
    /// `[sum(face_vertex_counts)]`, each < num_points; faces wound counter-clockwise seen from outside.
    pub face_vertex_indices: Vec<u32>,
    pub uvs: Option<UvSet>,
}

impl MeshTopology {
    /// All-triangle topology from `[num_faces][3]` indices.
    pub fn triangles(num_points: usize, faces: &[[u32; 3]]) -> Self {
        MeshTopology {
            num_points,
            face_vertex_counts: vec![3; faces.len()],
            face_vertex_indices: faces.iter().flatten().copied().collect(),
            uvs: None,
        }
    }

    pub fn num_corners(&self) -> usize {
        self.face_vertex_indices.len()
    }

    /// Checks the invariants the writers rely on; `path` names the cache in the error.
    pub fn validate(&self, path: &Path, mesh: &str) -> CacheResult<()> {
        let bad = |field, message: String| CacheError::invalid(path, field, format!("mesh '{mesh}': {message}"));
        if self.num_points == 0 {
            return Err(bad("points", "a mesh needs at least one point".into()));
        }
        if let Some(i) = self.face_vertex_counts.iter().position(|&c| c < 3) {
            return Err(bad("faceVertexCounts", format!("face {i} has fewer than 3 vertices")));
        }
        let corners: u64 = self.face_vertex_counts.iter().map(|&c| c as u64).sum();
        if corners != self.face_vertex_indices.len() as u64 {
            return Err(bad(
                "faceVertexIndices",
                format!(
                    "faceVertexCounts sum to {corners} but there are {} indices",
                    self.face_vertex_indices.len()
                ),
            ));
        }
        if let Some(i) = self
            .face_vertex_indices
            .iter()
            .position(|&v| v as usize >= self.num_points)
        {
            return Err(bad(
                "faceVertexIndices",
                format!("index {i} points past {} points", self.num_points),
            ));
        }
        if self.face_vertex_indices.len() > i32::MAX as usize || self.num_points > i32::MAX as usize {
            return Err(bad("faceVertexIndices", "more than 2^31 elements".into()));
        }
        match &self.uvs {
            None => {}
            Some(UvSet::Vertex(v)) if v.len() != self.num_points => {
                return Err(bad(
                    "primvars:st",
                    format!("{} vertex UVs for {} points", v.len(), self.num_points),
                ));
            }
            Some(UvSet::Vertex(v)) => finite_2(path, mesh, "primvars:st", v)?,
            Some(UvSet::FaceVarying { values, indices }) => {
                if indices.len() != self.num_corners() {
                    return Err(bad(
                        "primvars:st:indices",
                        format!("{} UV indices for {} face corners", indices.len(), self.num_corners()),
                    ));
                }
                if let Some(i) = indices.iter().position(|&u| u as usize >= values.len()) {
                    return Err(bad(
                        "primvars:st:indices",
                        format!("index {i} points past {} UVs", values.len()),
                    ));
                }
                finite_2(path, mesh, "primvars:st", values)?;
            }
        }
        Ok(())
    }
}

fn finite_2(path: &Path, mesh: &str, field: &'static str, v: &[[f32; 2]]) -> CacheResult<()> {
    match v.iter().flatten().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(CacheError::NonFinite {
            path: path.into(),
            frame: 0,
            mesh: mesh.into(),
            field,
            index: i / 2,
            value: v[i / 2][i % 2],
        }),
    }
}

/// One mesh of a cache: its prim/node name, its topology and which per-frame fields it carries.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshDesc {
    /// A valid identifier (`[A-Za-z_][A-Za-z0-9_]*`): it becomes a USD prim name and a glTF node name.
    pub name: String,
    pub topology: MeshTopology,
    pub has_normals: bool,
    pub has_velocities: bool,
}

/// What a cache holds, fixed at `create`.
#[derive(Clone, Debug, PartialEq)]
pub struct CacheMeta {
    /// Root prim / scene name (an identifier).
    pub root_name: String,
    /// Frames per second of the motion; USD timeCodesPerSecond = framesPerSecond = fps.
    pub fps: f64,
    /// Frame number of the first frame written (USD time code, PC2 start frame).
    pub start_frame: i64,
    /// Garment first, then optionally the body; each `write_frame` carries one `MeshFrame` per entry.
    pub meshes: Vec<MeshDesc>,
    /// Where the cache came from (`source` motion, `garment`, `generator`, ...): USD layer
    /// `customLayerData["drape"]`, glTF `asset.extras.drape`; PC2 has no place for it.
    pub provenance: Vec<(String, String)>,
}

impl CacheMeta {
    pub fn validate(&self, path: &Path) -> CacheResult<()> {
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(CacheError::invalid(
                path,
                "fps",
                format!("must be positive, got {}", self.fps),
            ));
        }
        if self.meshes.is_empty() {
            return Err(CacheError::invalid(path, "meshes", "a cache needs at least one mesh"));
        }
        check_identifier(path, "root_name", &self.root_name)?;
        for (i, m) in self.meshes.iter().enumerate() {
            check_identifier(path, "mesh name", &m.name)?;
            if self.meshes[..i].iter().any(|o| o.name == m.name) {
                return Err(CacheError::invalid(
                    path,
                    "mesh name",
                    format!("'{}' used twice", m.name),
                ));
            }
            m.topology.validate(path, &m.name)?;
        }
        Ok(())
    }
}

pub(crate) fn check_identifier(path: &Path, field: &'static str, name: &str) -> CacheResult<()> {
    let mut chars = name.chars();
    let ok = matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_');
    if ok {
        Ok(())
    } else {
        Err(CacheError::invalid(
            path,
            field,
            format!("'{name}' is not an identifier"),
        ))
    }
}

/// (field name, values if given, whether the mesh carries that field).
type FieldCheck<'a> = (&'static str, Option<&'a [[f32; 3]]>, bool);

/// One frame of one mesh. Slices borrow the producer's buffers: writers copy nothing they do not write.
#[derive(Clone, Copy, Debug)]
pub struct MeshFrame<'a> {
    /// `[num_points][3]`, metres.
    pub points: &'a [[f32; 3]],
    /// `[num_points][3]`, unit length; required iff `MeshDesc::has_normals`.
    pub normals: Option<&'a [[f32; 3]]>,
    /// `[num_points][3]`, metres per second; required iff `MeshDesc::has_velocities`.
    pub velocities: Option<&'a [[f32; 3]]>,
}

impl<'a> MeshFrame<'a> {
    pub fn points(points: &'a [[f32; 3]]) -> Self {
        MeshFrame {
            points,
            normals: None,
            velocities: None,
        }
    }

    /// Checks lengths against the topology and that every value is finite. `frame` is the frame index.
    pub fn validate(&self, path: &Path, frame: u64, desc: &MeshDesc) -> CacheResult<()> {
        let n = desc.topology.num_points;
        let fields: [FieldCheck<'_>; 3] = [
            ("points", Some(self.points), true),
            ("normals", self.normals, desc.has_normals),
            ("velocities", self.velocities, desc.has_velocities),
        ];
        for (field, values, wanted) in fields {
            let shape = |got| CacheError::Shape {
                path: path.into(),
                frame,
                mesh: desc.name.clone(),
                field,
                expected: n,
                got,
            };
            match (values, wanted) {
                (Some(v), true) => {
                    if v.len() != n {
                        return Err(shape(v.len()));
                    }
                    if let Some(i) = v.iter().flatten().position(|x| !x.is_finite()) {
                        return Err(CacheError::NonFinite {
                            path: path.into(),
                            frame,
                            mesh: desc.name.clone(),
                            field,
                            index: i / 3,
                            value: v[i / 3][i % 3],
                        });
                    }
                }
                (None, true) => return Err(shape(0)),
                (Some(v), false) => return Err(shape(v.len()).with_expected(0)),
                (None, false) => {}
            }
        }
        Ok(())
    }
}

impl CacheError {
    fn with_expected(self, e: usize) -> Self {
        match self {
            CacheError::Shape {
                path,
                frame,
                mesh,
                field,
                got,
                ..
            } => CacheError::Shape {
                path,
                frame,
                mesh,
                field,
                expected: e,
                got,
            },
            other => other,
        }
    }
}

/// Checks a whole frame (one `MeshFrame` per mesh of `meta`).
pub(crate) fn validate_frames(path: &Path, frame: u64, meta: &CacheMeta, frames: &[MeshFrame<'_>]) -> CacheResult<()> {
    if frames.len() != meta.meshes.len() {
        return Err(CacheError::Shape {
            path: path.into(),
            frame,
            mesh: "*".into(),
            field: "meshes",
            expected: meta.meshes.len(),
            got: frames.len(),
        });
    }
    frames
        .iter()
        .zip(&meta.meshes)
        .try_for_each(|(f, d)| f.validate(path, frame, d))
}

/// Axis-aligned bounds `[min, max]` of `[n][3]` points (n >= 1).
pub fn extent(points: &[[f32; 3]]) -> [[f32; 3]; 2] {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    [lo, hi]
}

/// A cache being written frame by frame. Object safe, so sinks can hold `Box<dyn AnimatedMeshWriter>`.
pub trait AnimatedMeshWriter: Send {
    /// Appends the next frame: one `MeshFrame` per `CacheMeta::meshes` entry, in order.
    fn write_frame(&mut self, frames: &[MeshFrame<'_>]) -> CacheResult<()>;
    /// Completes the cache and moves it to its final name(s); returns the files written.
    fn finish(self: Box<Self>) -> CacheResult<Vec<PathBuf>>;
    /// Removes everything written so far (temporaries and completed chunks).
    fn abort(self: Box<Self>);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri() -> MeshDesc {
        MeshDesc {
            name: "garment".into(),
            topology: MeshTopology::triangles(3, &[[0, 1, 2]]),
            has_normals: true,
            has_velocities: false,
        }
    }

    #[test]
    fn nan_is_named_by_frame_field_and_index() {
        let p = [[0.0, 0.0, 0.0], [1.0, f32::NAN, 0.0], [0.0, 1.0, 0.0]];
        let n = [[0.0, 0.0, 1.0]; 3];
        let f = MeshFrame {
            points: &p,
            normals: Some(&n),
            velocities: None,
        };
        let e = f.validate(Path::new("x.usdc"), 7, &tri()).unwrap_err().to_string();
        assert!(
            e.contains("x.usdc") && e.contains("frame 7") && e.contains("'points'") && e.contains("element 1"),
            "{e}"
        );
    }

    #[test]
    fn topology_change_is_a_shape_error() {
        let p = [[0.0; 3]; 4];
        let n = [[0.0, 0.0, 1.0]; 4];
        let f = MeshFrame {
            points: &p,
            normals: Some(&n),
            velocities: None,
        };
        let e = f.validate(Path::new("x.usdc"), 3, &tri()).unwrap_err().to_string();
        assert!(e.contains("expected 3 elements, got 4"), "{e}");
    }

    #[test]
    fn bad_topology_rejected() {
        let mut t = MeshTopology::triangles(3, &[[0, 1, 3]]);
        assert!(t.validate(Path::new("x"), "g").is_err());
        t.face_vertex_indices[2] = 2;
        t.face_vertex_counts[0] = 4;
        assert!(t.validate(Path::new("x"), "g").is_err());
        assert!(check_identifier(Path::new("x"), "name", "1abc").is_err());
        assert!(check_identifier(Path::new("x"), "name", "Body_01").is_ok());
    }

    #[test]
    fn extent_is_min_max() {
        assert_eq!(
            extent(&[[1.0, -2.0, 3.0], [-1.0, 5.0, 0.5]]),
            [[-1.0, -2.0, 0.5], [1.0, 5.0, 3.0]]
        );
    }
}
