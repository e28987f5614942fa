//! A garment on disk: `NAME.obj` (rest positions for the recorded shape, faces) and `NAME.garment.json`
//! (the mask: topology, topology vertex of each OBJ vertex, topology face of each OBJ face; the kind
//! and parameters it was made with; the shape `betas` the OBJ is in).

use std::path::{Path, PathBuf};

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::garment::mesh::{CornerUv, ObjError, ObjMesh, read_obj_mesh};
use crate::garment::{Garment, GarmentKind, GarmentParams, Topology, TopologyKind};

pub const FORMAT: &str = "drape-garment";
pub const VERSION: u32 = 1;

#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct MaskFile {
    pub format: String,
    pub version: u32,
    pub name: String,
    pub kind: Option<GarmentKind>,
    pub params: Option<GarmentParams>,
    pub topology: TopologyKind,
    /// Vertex count of the topology the indices refer to (a check against the wrong body).
    pub topology_vertices: usize,
    pub betas: Vec<f32>,
    /// [N] topology vertex of OBJ vertex i.
    pub vertices: Vec<u32>,
    /// [F] topology face of OBJ face f.
    pub topology_faces: Vec<u32>,
}

#[derive(Debug, thiserror::Error)]
pub enum GarmentFileError {
    #[error(transparent)]
    Write(#[from] drape_formats::atomic::WriteError),
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    Json { path: PathBuf, message: String },
    #[error(transparent)]
    Obj(#[from] ObjError),
    #[error(transparent)]
    Name(#[from] drape_formats::names::BadName),
    #[error("{}: field `{field}`: {message}", path.display())]
    Mismatch {
        path: PathBuf,
        field: &'static str,
        message: String,
    },
}

/// The mask file beside a garment OBJ.
pub fn mask_path(obj: &Path) -> PathBuf {
    obj.with_extension("garment.json")
}

/// Write `DIR/NAME.obj` and `DIR/NAME.garment.json` with the garment shaped by `betas`; `uv` (per face
/// corner) goes into the OBJ as `vt` and `f v/vt`.
pub fn write(
    dir: &Path,
    g: &Garment,
    topo: &Topology,
    params: Option<&GarmentParams>,
    betas: &[f32],
    uv: Option<&CornerUv>,
) -> Result<PathBuf, GarmentFileError> {
    // The name is the file's: one plain component, so the files stay in `dir`.
    drape_formats::names::check_file_name("garment name", &g.name)?;
    std::fs::create_dir_all(dir).map_err(|e| drape_formats::atomic::WriteError::new(dir, "create folder", e))?;
    let obj = dir.join(format!("{}.obj", g.name));
    let verts = g.shaped(topo, betas);
    let note = format!(
        "drape garment `{}` on the {} topology, {} vertices; mask in {}",
        g.name,
        g.topology.name(),
        g.num_vertices(),
        mask_path(&obj).file_name().unwrap_or_default().to_string_lossy()
    );
    let obj_text = match uv.filter(|u| u.indices.len() == 3 * g.faces.len()) {
        Some(u) => crate::obj::to_obj_uv(&verts, &g.faces, &u.values, &u.indices, &note),
        None => crate::obj::to_obj(&verts, &g.faces, &note),
    };
    let m = MaskFile {
        format: FORMAT.into(),
        version: VERSION,
        name: g.name.clone(),
        kind: g.kind,
        params: params.copied(),
        topology: g.topology,
        topology_vertices: topo.rest.len(),
        betas: betas.to_vec(),
        vertices: g.vertices.clone(),
        topology_faces: g.topology_faces.clone(),
    };
    let mp = mask_path(&obj);
    let text = serde_json::to_string(&m).map_err(|e| GarmentFileError::Json {
        path: mp.clone(),
        message: e.to_string(),
    })?;
    // The OBJ and its mask are one garment: both written, then both renamed into place (a full disk
    // left a new OBJ without its mask).
    use drape_formats::atomic::{AtomicFile, WriteError};
    use std::io::Write as _;
    let mut files = Vec::with_capacity(2);
    for (path, bytes) in [(&obj, obj_text.as_bytes()), (&mp, text.as_bytes())] {
        let mut f = AtomicFile::create(path)?;
        f.out()
            .write_all(bytes)
            .map_err(|e| WriteError::new(path, "write", e))?;
        files.push(f);
    }
    AtomicFile::commit_together(files)?;
    Ok(obj)
}

/// Read a garment's mask file only (to learn its topology before loading it).
pub fn read_mask(obj: &Path) -> Result<MaskFile, GarmentFileError> {
    let mp = mask_path(obj);
    use drape_formats::limits::{SETTINGS_BYTES, read_text_limited};
    let text = read_text_limited(&mp, "garment mask", SETTINGS_BYTES).map_err(|source| GarmentFileError::Read {
        path: mp.clone(),
        source,
    })?;
    let m: MaskFile = serde_json::from_str(&text).map_err(|e| GarmentFileError::Json {
        path: mp.clone(),
        message: e.to_string(),
    })?;
    if m.format != FORMAT || m.version != VERSION {
        return Err(GarmentFileError::Mismatch {
            path: mp,
            field: "format",
            message: format!("expected {FORMAT} version {VERSION}, found {} {}", m.format, m.version),
        });
    }
    Ok(m)
}

/// Read a garment written by [`write`], on its topology `topo`.
pub fn read(obj: &Path, topo: &Topology) -> Result<Garment, GarmentFileError> {
    Ok(read_with_uv(obj, topo)?.0)
}

/// [`read`] with the OBJ's texture coordinates, where it has them for every face.
pub fn read_with_uv(obj: &Path, topo: &Topology) -> Result<(Garment, Option<CornerUv>), GarmentFileError> {
    let m = read_mask(obj)?;
    let mp = mask_path(obj);
    let bad = |field: &'static str, message: String| GarmentFileError::Mismatch {
        path: mp.clone(),
        field,
        message,
    };
    if m.topology != topo.kind || m.topology_vertices != topo.rest.len() {
        return Err(bad(
            "topology",
            format!(
                "the mask is for the {} topology of {} vertices, the body gives {} of {}",
                m.topology.name(),
                m.topology_vertices,
                topo.kind.name(),
                topo.rest.len()
            ),
        ));
    }
    let ObjMesh {
        vertices: verts,
        faces,
        uv,
    } = read_obj_mesh(obj)?;
    if verts.len() != m.vertices.len() {
        return Err(bad(
            "vertices",
            format!("{} indices for {} OBJ vertices", m.vertices.len(), verts.len()),
        ));
    }
    if faces.len() != m.topology_faces.len() {
        return Err(bad(
            "topology_faces",
            format!("{} entries for {} OBJ faces", m.topology_faces.len(), faces.len()),
        ));
    }
    if let Some(v) = m.vertices.iter().find(|&&v| v as usize >= topo.rest.len()) {
        return Err(bad("vertices", format!("index {v} is outside the topology")));
    }
    if let Some(f) = m.topology_faces.iter().find(|&&f| f as usize >= topo.faces.len()) {
        return Err(bad("topology_faces", format!("face {f} is outside the topology")));
    }
    let mut g = Garment {
        name: m.name,
        kind: m.kind,
        topology: m.topology,
        vertices: m.vertices,
        rest: verts,
        faces,
        topology_faces: m.topology_faces,
    };
    // The OBJ is in the recorded shape; canonical space is β = 0.
    let d = topo.binding.subset(&g.vertices).shape_offsets(&m.betas);
    g.rest = g.rest.iter().zip(d).map(|(p, d): (&Vec3, Vec3)| *p - d).collect();
    Ok((g, uv))
}
