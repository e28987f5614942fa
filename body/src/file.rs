//! The `.dbody` body model file (format version 1): what the default body ships in.
//!
//! Layout, all little-endian:
//!
//! | bytes | content |
//! |---|---|
//! | 0..8 | magic `DRAPEBDY` |
//! | 8..12 | u32 format version (1) |
//! | 12..16 | u32 header length H |
//! | 16..16+H | UTF-8 JSON header ([`Header`]) |
//! | then | zero padding to a multiple of 8 bytes; this is the data start |
//! | data start.. | arrays, each at `offset` bytes from the data start, `dtype` f32 / u32 / u16 |
//!
//! Arrays (shapes in the header; V vertices, T triangles, J joints, B betas, K influences):
//! `template` f32 [V, 3] · `faces` u32 [T, 3] · `shapedirs` f32 [V, 3, B] · `posedirs` f32 [V, 3, 9(J−1)]
//! (optional) · `regressor_row_starts` u32 [J + 1] · `regressor_vertices` u32 [nnz] ·
//! `regressor_weights` f32 [nnz] · `skin_joints` u16 [V, K] · `skin_weights` f32 [V, K] ·
//! `bone_tails` f32 [J, 3] (optional). Units metres, Y up, the body facing +Z.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::model::{BodyModel, JointRegressor, SkinWeights};

pub const MAGIC: &[u8; 8] = b"DRAPEBDY";
pub const VERSION: u32 = 1;

#[derive(Debug, thiserror::Error)]
pub enum BodyFileError {
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: field `{field}`: {message}", path.display())]
    Invalid {
        path: PathBuf,
        field: String,
        message: String,
    },
    #[error(transparent)]
    Write(#[from] drape_formats::atomic::WriteError),
}

/// One array's place in the data section.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ArrayRef {
    pub dtype: String,
    pub shape: Vec<u64>,
    pub offset: u64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct JointEntry {
    pub name: String,
    pub parent: Option<usize>,
}

/// The JSON header.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Header {
    pub format: String,
    pub version: u32,
    pub name: String,
    pub units: String,
    pub up: String,
    pub facing: String,
    /// Where the data came from and under which licence.
    pub licence: String,
    pub source: String,
    pub joints: Vec<JointEntry>,
    pub num_betas: usize,
    /// Free-form build facts (sample count, explained variance, regressor error, ...).
    #[serde(default)]
    pub build: BTreeMap<String, serde_json::Value>,
    pub arrays: BTreeMap<String, ArrayRef>,
}

/// Extra facts written into the header next to the model.
#[derive(Clone, Debug, Default)]
pub struct Provenance {
    pub licence: String,
    pub source: String,
    pub build: BTreeMap<String, serde_json::Value>,
}

struct Writer {
    data: Vec<u8>,
    arrays: BTreeMap<String, ArrayRef>,
}

impl Writer {
    fn put(&mut self, name: &str, dtype: &str, shape: &[u64], bytes: impl Iterator<Item = u8>) {
        while !self.data.len().is_multiple_of(8) {
            self.data.push(0);
        }
        let offset = self.data.len() as u64;
        self.data.extend(bytes);
        self.arrays.insert(
            name.into(),
            ArrayRef {
                dtype: dtype.into(),
                shape: shape.to_vec(),
                offset,
            },
        );
    }
    fn f32s(&mut self, name: &str, shape: &[u64], v: &[f32]) {
        self.put(name, "f32", shape, v.iter().flat_map(|x| x.to_le_bytes()));
    }
}

fn flat3(v: &[Vec3]) -> Vec<f32> {
    v.iter().flat_map(|p| p.to_array()).collect()
}

/// Serialise a model into `.dbody` bytes.
pub fn to_bytes(m: &BodyModel, prov: &Provenance) -> Vec<u8> {
    let (v, j, b) = (m.num_vertices() as u64, m.num_joints() as u64, m.num_betas as u64);
    let mut w = Writer {
        data: vec![],
        arrays: BTreeMap::new(),
    };
    w.f32s("template", &[v, 3], &flat3(&m.template));
    w.put(
        "faces",
        "u32",
        &[m.faces.len() as u64, 3],
        m.faces.iter().flatten().flat_map(|x| x.to_le_bytes()),
    );
    w.f32s("shapedirs", &[v, 3, b], &m.shapedirs);
    if let Some(p) = &m.posedirs {
        w.f32s("posedirs", &[v, 3, 9 * (j - 1)], p);
    }
    let r = &m.regressor;
    w.put(
        "regressor_row_starts",
        "u32",
        &[j + 1],
        r.row_starts.iter().flat_map(|x| x.to_le_bytes()),
    );
    w.put(
        "regressor_vertices",
        "u32",
        &[r.vertices.len() as u64],
        r.vertices.iter().flat_map(|x| x.to_le_bytes()),
    );
    w.f32s("regressor_weights", &[r.weights.len() as u64], &r.weights);
    let k = m.skin.per_vertex as u64;
    w.put(
        "skin_joints",
        "u16",
        &[v, k],
        m.skin.joints.iter().flat_map(|x| x.to_le_bytes()),
    );
    w.f32s("skin_weights", &[v, k], &m.skin.weights);
    if let Some(t) = &m.bone_tails {
        w.f32s("bone_tails", &[j, 3], &flat3(t));
    }
    let header = Header {
        format: "drape-body".into(),
        version: VERSION,
        name: m.name.clone(),
        units: "metres".into(),
        up: "+Y".into(),
        facing: "+Z".into(),
        licence: prov.licence.clone(),
        source: prov.source.clone(),
        joints: m
            .joint_names
            .iter()
            .zip(&m.parents)
            .map(|(n, p)| JointEntry {
                name: n.clone(),
                parent: *p,
            })
            .collect(),
        num_betas: m.num_betas,
        build: prov.build.clone(),
        arrays: w.arrays,
    };
    let json = serde_json::to_vec_pretty(&header).expect("header serialises");
    let mut out = Vec::with_capacity(16 + json.len() + 8 + w.data.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(&json);
    while !out.len().is_multiple_of(8) {
        out.push(0);
    }
    out.extend_from_slice(&w.data);
    out
}

/// Write a model to a `.dbody` file atomically (drape_formats::atomic: no half-written file is left).
pub fn write(path: &Path, m: &BodyModel, prov: &Provenance) -> Result<(), BodyFileError> {
    Ok(drape_formats::atomic::write_bytes(path, &to_bytes(m, prov))?)
}

/// Read a `.dbody` file.
pub fn read(path: &Path) -> Result<(BodyModel, Header), BodyFileError> {
    let bytes = drape_formats::limits::read_limited(path, "body file", drape_formats::limits::MESH_BYTES).map_err(
        |source| BodyFileError::Io {
            path: path.to_path_buf(),
            source,
        },
    )?;
    from_bytes(path, &bytes)
}

/// An array's bytes and shape.
type Raw<'a> = (&'a [u8], Vec<u64>);

/// Parse `.dbody` bytes; `path` is only for errors.
pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<(BodyModel, Header), BodyFileError> {
    let bad = |field: &str, message: String| BodyFileError::Invalid {
        path: path.to_path_buf(),
        field: field.into(),
        message,
    };
    if bytes.len() < 16 || &bytes[..8] != MAGIC {
        return Err(bad("magic", "not a drape body file (no DRAPEBDY magic)".into()));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
    if version != VERSION {
        return Err(bad(
            "version",
            format!("format version {version}, this build reads {VERSION}"),
        ));
    }
    let hlen = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let hend = 16usize
        .checked_add(hlen)
        .filter(|e| *e <= bytes.len())
        .ok_or_else(|| bad("header", "truncated".into()))?;
    let header: Header = serde_json::from_slice(&bytes[16..hend]).map_err(|e| bad("header", e.to_string()))?;
    let data = &bytes[hend.next_multiple_of(8).min(bytes.len())..];
    let arr = |name: &str, dtype: &str, elem: usize| -> Result<Option<Raw<'_>>, BodyFileError> {
        let Some(a) = header.arrays.get(name) else {
            return Ok(None);
        };
        if a.dtype != dtype {
            return Err(bad(name, format!("dtype {} (expected {dtype})", a.dtype)));
        }
        let n = a
            .shape
            .iter()
            .try_fold(1u64, |acc, d| acc.checked_mul(*d))
            .ok_or_else(|| bad(name, "shape overflows".into()))?;
        let len = (n as usize)
            .checked_mul(elem)
            .ok_or_else(|| bad(name, "shape overflows".into()))?;
        let start = a.offset as usize;
        let slice = data
            .get(start..start.saturating_add(len))
            .ok_or_else(|| bad(name, "runs past the end of the file (truncated?)".into()))?;
        Ok(Some((slice, a.shape.clone())))
    };
    let need =
        |name: &str, dtype: &str, elem: usize| arr(name, dtype, elem)?.ok_or_else(|| bad(name, "missing".into()));
    let f32s = |b: &[u8]| -> Vec<f32> {
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect()
    };
    let u32s = |b: &[u8]| -> Vec<u32> {
        b.chunks_exact(4)
            .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
            .collect()
    };
    let vec3s = |v: Vec<f32>| -> Vec<Vec3> { v.chunks_exact(3).map(Vec3::from_slice).collect() };
    let (t, ts) = need("template", "f32", 4)?;
    if ts.len() != 2 || ts[1] != 3 {
        return Err(bad("template", format!("shape {ts:?}, expected [V, 3]")));
    }
    let (f, fs) = need("faces", "u32", 4)?;
    if fs.len() != 2 || fs[1] != 3 {
        return Err(bad("faces", format!("shape {fs:?}, expected [T, 3]")));
    }
    let (s, _) = need("shapedirs", "f32", 4)?;
    let posedirs = arr("posedirs", "f32", 4)?.map(|(b, _)| f32s(b));
    let (rs, _) = need("regressor_row_starts", "u32", 4)?;
    let (rv, _) = need("regressor_vertices", "u32", 4)?;
    let (rw, _) = need("regressor_weights", "f32", 4)?;
    let (sj, sjs) = need("skin_joints", "u16", 2)?;
    let (sw, _) = need("skin_weights", "f32", 4)?;
    let tails = arr("bone_tails", "f32", 4)?.map(|(b, _)| vec3s(f32s(b)));
    let faces: Vec<[u32; 3]> = u32s(f).chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let model = BodyModel {
        name: header.name.clone(),
        joint_names: header.joints.iter().map(|j| j.name.clone()).collect(),
        parents: header.joints.iter().map(|j| j.parent).collect(),
        template: vec3s(f32s(t)),
        faces,
        num_betas: header.num_betas,
        shapedirs: f32s(s),
        posedirs,
        regressor: JointRegressor {
            row_starts: u32s(rs),
            vertices: u32s(rv),
            weights: f32s(rw),
        },
        skin: SkinWeights {
            per_vertex: sjs.get(1).copied().unwrap_or(0) as usize,
            joints: sj.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect(),
            weights: f32s(sw),
        },
        bone_tails: tails,
    };
    model.validate().map_err(|m| bad("model", m))?;
    Ok((model, header))
}
