//! A user's own SMPL model in the usual converted `.npz` form: `v_template` [V, 3], `shapedirs`
//! [V, 3, B], `posedirs` [V, 3, 207], `J_regressor` [24, V] (dense), `weights` [V, 24], `kintree_table`
//! [2, 24] and `f` [T, 3]. SMPL is metres, Y up, facing +Z like drape, so nothing is converted.

use std::path::{Path, PathBuf};

use drape_formats::motion::amass::{array_f64, has};
use drape_formats::motion::smpl::SMPL24_NAMES;
use drape_formats::npz::NpzArchive;
use glam::Vec3;

use crate::model::{BodyModel, JointRegressor, SkinWeights};

#[derive(Debug, thiserror::Error)]
pub enum SmplLoadError {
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
}

/// Skinning influences kept per vertex from SMPL's dense weights (SMPL vertices have at most a few).
const MAX_INFLUENCES: usize = 8;

pub fn load(path: &Path) -> Result<BodyModel, SmplLoadError> {
    let bytes = drape_formats::limits::read_limited(path, "body file", drape_formats::limits::MESH_BYTES).map_err(
        |source| SmplLoadError::Io {
            path: path.to_path_buf(),
            source,
        },
    )?;
    let bad = |field: &str, message: String| SmplLoadError::Invalid {
        path: path.to_path_buf(),
        field: field.into(),
        message,
    };
    let mut npz = NpzArchive::new(std::io::Cursor::new(&bytes[..]))
        .map_err(|e| bad("npz", format!("not a valid .npz archive: {e}")))?;
    let has_posedirs = has(&npz, "posedirs");
    let mut get = |name: &str, ndim: usize| -> Result<(Vec<f64>, Vec<usize>), SmplLoadError> {
        let (v, s) = array_f64(path, &mut npz, name).map_err(|e| bad(name, e.to_string()))?;
        if s.len() != ndim {
            return Err(bad(name, format!("expected {ndim} dimensions, found shape {s:?}")));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(bad(name, "holds non-finite values".into()));
        }
        Ok((v, s.iter().map(|&d| d as usize).collect()))
    };
    let (vt, vs) = get("v_template", 2)?;
    let nv = vs[0];
    if vs[1] != 3 {
        return Err(bad("v_template", format!("shape {vs:?}, expected [V, 3]")));
    }
    let (sd, ss) = get("shapedirs", 3)?;
    if ss[0] != nv || ss[1] != 3 {
        return Err(bad("shapedirs", format!("shape {ss:?}, expected [{nv}, 3, B]")));
    }
    let (jr, js) = get("J_regressor", 2)?;
    let nj = js[0];
    if js[1] != nv || nj == 0 {
        return Err(bad("J_regressor", format!("shape {js:?}, expected [J, {nv}]")));
    }
    let (w, ws) = get("weights", 2)?;
    if ws != [nv, nj] {
        return Err(bad("weights", format!("shape {ws:?}, expected [{nv}, {nj}]")));
    }
    let (kt, ks) = get("kintree_table", 2)?;
    if ks != [2, nj] {
        return Err(bad("kintree_table", format!("shape {ks:?}, expected [2, {nj}]")));
    }
    let (f, fs) = get("f", 2)?;
    if fs.len() != 2 || fs[1] != 3 {
        return Err(bad("f", format!("shape {fs:?}, expected [T, 3]")));
    }
    let posedirs = if has_posedirs {
        let (p, ps) = get("posedirs", 3)?;
        if ps != [nv, 3, 9 * (nj - 1)] {
            return Err(bad(
                "posedirs",
                format!("shape {ps:?}, expected [{nv}, 3, {}]", 9 * (nj - 1)),
            ));
        }
        Some(p.into_iter().map(|x| x as f32).collect())
    } else {
        None
    };
    // kintree_table[0] holds parents; the root's entry is −1 or u32::MAX depending on the converter.
    let parents: Vec<Option<usize>> = kt[..nj]
        .iter()
        .map(|&p| (p >= 0.0 && (p as usize) < nj).then_some(p as usize))
        .collect();
    let (skin, _) = SkinWeights::from_dense(
        &w.iter().map(|&x| x as f32).collect::<Vec<_>>(),
        nv,
        nj,
        MAX_INFLUENCES.min(nj),
    );
    let names = (0..nj)
        .map(|j| {
            if nj == 24 {
                SMPL24_NAMES[j].to_string()
            } else {
                format!("joint_{j}")
            }
        })
        .collect();
    let faces = f
        .chunks_exact(3)
        .map(|c| [c[0] as u32, c[1] as u32, c[2] as u32])
        .collect();
    let model = BodyModel {
        name: path
            .file_stem()
            .map_or("smpl".into(), |s| s.to_string_lossy().into_owned()),
        joint_names: names,
        parents,
        template: vt
            .chunks_exact(3)
            .map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32))
            .collect(),
        faces,
        num_betas: ss[2],
        shapedirs: sd.into_iter().map(|x| x as f32).collect(),
        posedirs,
        regressor: JointRegressor::from_dense(&jr.iter().map(|&x| x as f32).collect::<Vec<_>>(), nj, nv),
        skin,
        bone_tails: None,
    };
    model.validate().map_err(|m| bad("model", m))?;
    Ok(model)
}
