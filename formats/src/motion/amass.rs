//! AMASS `.npz` motion (SMPL, SMPL-H or SMPL-X parameters per frame).
//!
//! Arrays: `poses` [F, 72 | 156 | 165] axis-angle (or the split `root_orient` [F, 3] + `pose_body`
//! [F, 63] of newer releases), `trans` [F, 3] metres, `betas` [B], `gender` (a unicode string array),
//! `mocap_framerate` (or `mocap_frame_rate`) scalar. AMASS is Z up: converted to Y up here.

use std::io::{Read, Seek};
use std::path::Path;

use crate::npz::NpzArchive;

use super::smpl::{SmplPoses, motion_from_smpl};
use super::{At, Gender, Motion, MotionError};

/// Read an AMASS `.npz` file.
pub fn read(path: &Path) -> Result<Motion, MotionError> {
    let bytes = super::read_bytes(path)?;
    parse(path, &bytes)
}

/// Parse AMASS `.npz` bytes; `path` is only for errors.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<Motion, MotionError> {
    let mut npz = NpzArchive::new(std::io::Cursor::new(bytes)).map_err(|e| {
        MotionError::invalid(
            path,
            At::default(),
            "npz",
            format!("not a valid .npz (zip) archive: {e}"),
        )
    })?;
    let fps_name = if has(&npz, "mocap_framerate") {
        "mocap_framerate"
    } else {
        "mocap_frame_rate"
    };
    let fps = scalar_f64(path, &mut npz, fps_name)?;
    let (poses, stride) = if has(&npz, "poses") {
        let (v, shape) = array_f64(path, &mut npz, "poses")?;
        if shape.len() != 2 {
            return Err(shape_err(path, "poses", "[frames, 72 | 156 | 165]", &shape));
        }
        (v, shape[1] as usize)
    } else if has(&npz, "root_orient") && has(&npz, "pose_body") {
        // Newer AMASS releases split the pose; reassemble the 72-value SMPL layout (hands at rest).
        let (ro, rs) = array_f64(path, &mut npz, "root_orient")?;
        let (pb, ps) = array_f64(path, &mut npz, "pose_body")?;
        if rs.len() != 2 || rs[1] != 3 {
            return Err(shape_err(path, "root_orient", "[frames, 3]", &rs));
        }
        if ps.len() != 2 || ps[1] != 63 || ps[0] != rs[0] {
            return Err(shape_err(path, "pose_body", &format!("[{}, 63]", rs[0]), &ps));
        }
        let f = rs[0] as usize;
        let mut v = vec![0.0; f * 72];
        for i in 0..f {
            v[i * 72..i * 72 + 3].copy_from_slice(&ro[i * 3..i * 3 + 3]);
            v[i * 72 + 3..i * 72 + 66].copy_from_slice(&pb[i * 63..i * 63 + 63]);
        }
        (v, 72)
    } else {
        return Err(MotionError::invalid(
            path,
            At::default(),
            "poses",
            "missing (neither `poses` nor `root_orient` + `pose_body`)",
        ));
    };
    let (trans, tshape) = array_f64(path, &mut npz, "trans")?;
    if tshape.len() != 2 || tshape[1] != 3 {
        return Err(shape_err(path, "trans", "[frames, 3]", &tshape));
    }
    let betas = if has(&npz, "betas") {
        let (b, _) = array_f64(path, &mut npz, "betas")?;
        Some(b.iter().map(|&x| x as f32).collect())
    } else {
        None
    };
    let gender = if has(&npz, "gender") {
        Some(read_gender(path, &mut npz)?)
    } else {
        None
    };
    if !(fps.is_finite() && fps > 0.0) {
        return Err(MotionError::invalid(
            path,
            At::default(),
            fps_name,
            format!("frame rate must be > 0, got {fps}"),
        ));
    }
    motion_from_smpl(SmplPoses {
        path,
        field: "poses",
        poses: &poses,
        stride,
        trans: &trans,
        fps: fps as f32,
        z_up: true,
        betas,
        gender,
    })
}

pub fn has<R: Read + Seek>(npz: &NpzArchive<R>, name: &str) -> bool {
    npz.array_names().any(|n| n == name)
}

fn shape_err(path: &Path, field: &str, want: &str, got: &[u64]) -> MotionError {
    MotionError::invalid(
        path,
        At::default(),
        field,
        format!("expected shape {want}, found {got:?}"),
    )
}

/// An array as f64 whatever its float or integer dtype, with its shape (also used by drape-body's SMPL
/// model loader).
pub fn array_f64<R: Read + Seek>(
    path: &Path,
    npz: &mut NpzArchive<R>,
    name: &str,
) -> Result<(Vec<f64>, Vec<u64>), MotionError> {
    let bad = |m: String| MotionError::invalid(path, At::default(), name, m);
    let file = npz
        .by_name(name)
        .map_err(|e| bad(format!("cannot read: {e}")))?
        .ok_or_else(|| bad("missing".into()))?;
    let shape = file.shape().to_vec();
    let n: u64 = shape.iter().product();
    if n > 200_000_000 {
        return Err(bad(format!("shape {shape:?} is too large")));
    }
    let dtype = file.dtype();
    let descr = dtype.descr();
    let v: Vec<f64> = match descr.trim_matches('\'').trim_start_matches(['<', '>', '|', '=']) {
        "f8" => file.into_vec::<f64>(),
        "f4" => file.into_vec::<f32>().map(|v| v.into_iter().map(f64::from).collect()),
        "i8" => file
            .into_vec::<i64>()
            .map(|v| v.into_iter().map(|x| x as f64).collect()),
        "i4" => file.into_vec::<i32>().map(|v| v.into_iter().map(f64::from).collect()),
        "u8" => file
            .into_vec::<u64>()
            .map(|v| v.into_iter().map(|x| x as f64).collect()),
        "u4" => file.into_vec::<u32>().map(|v| v.into_iter().map(f64::from).collect()),
        other => return Err(bad(format!("dtype `{other}` is not a number type"))),
    }
    .map_err(|e| bad(format!("corrupt data: {e}")))?;
    if v.len() as u64 != n {
        return Err(bad(format!("holds {} values, its shape {shape:?} says {n}", v.len())));
    }
    Ok((v, shape))
}

fn scalar_f64<R: Read + Seek>(path: &Path, npz: &mut NpzArchive<R>, name: &str) -> Result<f64, MotionError> {
    let (v, _) = array_f64(path, npz, name)?;
    match v.as_slice() {
        [x] => Ok(*x),
        _ => Err(MotionError::invalid(
            path,
            At::default(),
            name,
            format!("expected one value, found {}", v.len()),
        )),
    }
}

fn read_gender<R: Read + Seek>(path: &Path, npz: &mut NpzArchive<R>) -> Result<Gender, MotionError> {
    let bad = |m: String| MotionError::invalid(path, At::default(), "gender", m);
    let file = npz
        .by_name("gender")
        .map_err(|e| bad(format!("cannot read: {e}")))?
        .ok_or_else(|| bad("missing".into()))?;
    // AMASS stores a 0-d unicode array ('<U6'); some exports use bytes ('|S6'): npyz reads both as String.
    let v: Vec<String> = file
        .into_vec::<String>()
        .map_err(|e| bad(format!("not a string array: {e}")))?;
    let s = v.first().ok_or_else(|| bad("empty".into()))?;
    Gender::parse(s).ok_or_else(|| bad(format!("unknown gender `{s}`")))
}
