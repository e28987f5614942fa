//! Readers for the MakeHuman (MPFB2) asset files the body build uses: `base.obj`, the vertex-group
//! ranges, the cmu_mb rig and weights, and gzipped `.target` shape targets. Decimetres as stored.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use glam::Vec3;
use serde::Deserialize;

#[derive(Debug, thiserror::Error)]
pub enum AssetError {
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
}

fn invalid(path: &Path, message: impl Into<String>) -> AssetError {
    AssetError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn read_text(path: &Path) -> Result<String, AssetError> {
    std::fs::read_to_string(path).map_err(|source| AssetError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// `base.obj`: every vertex (decimetres) and the faces of one group as vertex-index polygons.
pub struct BaseMesh {
    /// [19158] all vertices, body and helpers.
    pub vertices: Vec<Vec3>,
    /// Polygons (0-based vertex indices) of the requested group.
    pub faces: Vec<Vec<u32>>,
}

pub fn read_obj(path: &Path, group: &str) -> Result<BaseMesh, AssetError> {
    let text = read_text(path)?;
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    let mut in_group = false;
    for (ln, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it.take(3).map(|s| s.parse().unwrap_or(f32::NAN)).collect();
                if c.len() != 3 || c.iter().any(|x| !x.is_finite()) {
                    return Err(invalid(path, format!("line {}: bad vertex", ln + 1)));
                }
                vertices.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("g") => in_group = it.next() == Some(group),
            Some("f") if in_group => {
                let poly: Option<Vec<u32>> = it
                    .map(|s| s.split('/').next()?.parse::<u32>().ok()?.checked_sub(1))
                    .collect();
                faces.push(poly.ok_or_else(|| invalid(path, format!("line {}: bad face", ln + 1)))?);
            }
            _ => {}
        }
    }
    if faces.is_empty() {
        return Err(invalid(path, format!("no faces in group `{group}`")));
    }
    Ok(BaseMesh { vertices, faces })
}

/// `basemesh_vertex_groups.json`: group name → inclusive index ranges.
pub fn read_groups(path: &Path) -> Result<BTreeMap<String, Vec<[u32; 2]>>, AssetError> {
    serde_json::from_str(&read_text(path)?).map_err(|e| invalid(path, e.to_string()))
}

#[derive(Deserialize, Debug, Clone)]
pub struct RigPoint {
    pub strategy: String,
    #[serde(default)]
    pub cube_name: Option<String>,
    #[serde(default)]
    pub vertex_indices: Option<Vec<u32>>,
}

#[derive(Deserialize, Debug, Clone)]
pub struct RigBone {
    pub parent: String,
    pub head: RigPoint,
    pub tail: RigPoint,
}

/// `rig.cmu_mb.json`: bone name → parent, head and tail placement.
pub fn read_rig(path: &Path) -> Result<BTreeMap<String, RigBone>, AssetError> {
    serde_json::from_str(&read_text(path)?).map_err(|e| invalid(path, e.to_string()))
}

#[derive(Deserialize)]
struct WeightsFile {
    weights: BTreeMap<String, Vec<(u32, f32)>>,
}

/// `weights.cmu_mb.json`: bone → [(vertex, weight)].
pub fn read_weights(path: &Path) -> Result<BTreeMap<String, Vec<(u32, f32)>>, AssetError> {
    let w: WeightsFile = serde_json::from_str(&read_text(path)?).map_err(|e| invalid(path, e.to_string()))?;
    Ok(w.weights)
}

/// A sparse shape target: (vertex, offset in decimetres).
pub type Target = Vec<(u32, Vec3)>;

/// Read a gzipped `.target` (`index dx dy dz` per line). A missing file is `Ok(None)`: MakeHuman
/// omits combinations it has no data for.
pub fn read_target(path: &Path) -> Result<Option<Target>, AssetError> {
    let Ok(file) = std::fs::File::open(path) else {
        return Ok(None);
    };
    let mut text = String::new();
    flate2::read::GzDecoder::new(file)
        .read_to_string(&mut text)
        .map_err(|source| AssetError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    let mut out = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let w: Vec<&str> = line.split_whitespace().collect();
        if w.is_empty() || w[0].starts_with('#') {
            continue;
        }
        let parsed = (w.len() == 4).then(|| {
            (
                w[0].parse::<u32>().ok(),
                w[1].parse::<f32>().ok(),
                w[2].parse::<f32>().ok(),
                w[3].parse::<f32>().ok(),
            )
        });
        match parsed {
            Some((Some(i), Some(x), Some(y), Some(z))) => out.push((i, Vec3::new(x, y, z))),
            _ => return Err(invalid(path, format!("line {}: expected `index dx dy dz`", ln + 1))),
        }
    }
    Ok(Some(out))
}
