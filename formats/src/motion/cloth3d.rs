//! CLOTH3D sequences: the `info.mat` of a sample (MATLAB v5 struct `info`).
//!
//! Fields used: `poses` [72, F] SMPL axis-angle per frame (column = frame), `trans` [3, F] metres,
//! `shape` [10] betas, `gender` (0 female, 1 male). CLOTH3D was made in Blender: Z up, converted to
//! Y up here. Its sequences are rendered at 30 fps and the file has no rate, so 30 is assumed.

use std::path::Path;

use super::mat5::{self, MatValue};
use super::smpl::{SmplPoses, motion_from_smpl};
use super::{At, Gender, Motion, MotionError};

/// CLOTH3D's frame rate (not stored in `info.mat`).
pub const FPS: f32 = 30.0;

pub fn read(path: &Path) -> Result<Motion, MotionError> {
    parse(path, &super::read_bytes(path)?)
}

pub fn parse(path: &Path, bytes: &[u8]) -> Result<Motion, MotionError> {
    let vars = mat5::parse(bytes).map_err(|e| MotionError::invalid(path, At::default(), "info.mat", e))?;
    let info = vars
        .get("info")
        .ok_or_else(|| MotionError::invalid(path, At::default(), "info", "no `info` struct in the file"))?;
    let num = |name: &str| -> Result<(&Vec<usize>, &Vec<f64>), MotionError> {
        match info.field(name) {
            Some(MatValue::Numeric { dims, data }) => Ok((dims, data)),
            Some(_) => Err(MotionError::invalid(
                path,
                At::default(),
                format!("info.{name}"),
                "is not a numeric array",
            )),
            None => Err(MotionError::invalid(
                path,
                At::default(),
                format!("info.{name}"),
                "missing",
            )),
        }
    };
    let (pd, poses) = num("poses")?;
    // MATLAB is column-major: a [72, F] array is frame after frame of 72 values, SMPL's layout.
    if pd.len() != 2 || pd[0] != 72 {
        return Err(MotionError::invalid(
            path,
            At::default(),
            "info.poses",
            format!("expected shape [72, frames], found {pd:?}"),
        ));
    }
    let (td, trans) = num("trans")?;
    if td.len() != 2 || td[0] != 3 {
        return Err(MotionError::invalid(
            path,
            At::default(),
            "info.trans",
            format!("expected shape [3, frames], found {td:?}"),
        ));
    }
    let betas = num("shape").ok().map(|(_, b)| b.iter().map(|&x| x as f32).collect());
    let gender = match info.field("gender") {
        Some(MatValue::Numeric { data, .. }) if !data.is_empty() => {
            Some(if data[0] >= 0.5 { Gender::Male } else { Gender::Female })
        }
        Some(MatValue::Char(s)) => Gender::parse(s),
        _ => None,
    };
    motion_from_smpl(SmplPoses {
        path,
        field: "info.poses",
        poses,
        stride: 72,
        trans,
        fps: FPS,
        z_up: true,
        betas,
        gender,
    })
}
