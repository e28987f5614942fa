//! The SMPL 24-joint skeleton that AMASS and CLOTH3D poses refer to, and the conversion of SMPL pose
//! vectors (axis-angle per joint) into a [`Motion`].
//!
//! The files carry no joint positions (those come from the SMPL model, which we cannot ship), so the
//! skeleton uses drape's own approximate adult T-pose proportions below. Retargeting only needs the
//! rest bone directions (T-pose: arms along ±X, legs down) and the leg length to scale root motion.

use std::path::Path;

use glam::{Quat, Vec3};

use super::{Gender, Motion, MotionError, Skeleton, SkeletonKind, quat_from_axis_angle};

/// The 24 SMPL joints, in SMPL order.
pub const SMPL24_NAMES: [&str; 24] = [
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hand",
    "right_hand",
];

/// SMPL's kinematic tree (`kintree_table[0]`), −1 for the root.
pub const SMPL24_PARENTS: [i32; 24] = [
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21,
];

/// Approximate parent-relative rest offsets of an adult in SMPL's T-pose, metres, Y up, facing +Z, the
/// body's left on +X. Left joints; the right ones mirror x.
const LEFT_OFFSETS: [(usize, [f32; 3]); 24] = [
    (0, [0.0, 0.0, 0.0]),
    (1, [0.06, -0.09, 0.0]),
    (2, [-0.06, -0.09, 0.0]),
    (3, [0.0, 0.11, -0.02]),
    (4, [0.04, -0.38, 0.0]),
    (5, [-0.04, -0.38, 0.0]),
    (6, [0.0, 0.13, 0.0]),
    (7, [0.0, -0.40, -0.04]),
    (8, [0.0, -0.40, -0.04]),
    (9, [0.0, 0.05, 0.02]),
    (10, [0.0, -0.06, 0.12]),
    (11, [0.0, -0.06, 0.12]),
    (12, [0.0, 0.21, -0.03]),
    (13, [0.07, 0.12, -0.01]),
    (14, [-0.07, 0.12, -0.01]),
    (15, [0.0, 0.09, 0.05]),
    (16, [0.11, 0.03, -0.01]),
    (17, [-0.11, 0.03, -0.01]),
    (18, [0.26, 0.0, -0.01]),
    (19, [-0.26, 0.0, -0.01]),
    (20, [0.25, 0.0, 0.0]),
    (21, [-0.25, 0.0, 0.0]),
    (22, [0.08, -0.01, -0.01]),
    (23, [-0.08, -0.01, -0.01]),
];

/// The SMPL-24 skeleton with drape's approximate T-pose offsets.
pub fn smpl24_skeleton() -> Skeleton {
    let mut ends = vec![None; 24];
    ends[15] = Some(Vec3::new(0.0, 0.2, 0.0));
    ends[22] = Some(Vec3::new(0.08, 0.0, 0.0));
    ends[23] = Some(Vec3::new(-0.08, 0.0, 0.0));
    ends[10] = Some(Vec3::new(0.0, 0.0, 0.05));
    ends[11] = Some(Vec3::new(0.0, 0.0, 0.05));
    Skeleton {
        kind: SkeletonKind::Smpl24,
        names: SMPL24_NAMES.iter().map(|s| s.to_string()).collect(),
        parents: SMPL24_PARENTS.iter().map(|&p| (p >= 0).then_some(p as usize)).collect(),
        offsets: LEFT_OFFSETS.iter().map(|(_, o)| Vec3::from_array(*o)).collect(),
        rest_rotations: vec![Quat::IDENTITY; 24],
        end_offsets: ends,
    }
}

/// The rotation that turns a Z-up world (AMASS, CLOTH3D, Blender) into drape's Y-up one: −90° about X
/// maps +Z to +Y and +Y to −Z.
pub fn z_up_to_y_up() -> Quat {
    Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2)
}

/// Raw SMPL-family pose data as the files hold it.
pub struct SmplPoses<'a> {
    pub path: &'a Path,
    /// Which field the poses came from, for errors (`poses`, `info.poses`).
    pub field: &'a str,
    /// [F * stride] axis-angle values, f64 as stored.
    pub poses: &'a [f64],
    /// Values per frame: 72 (SMPL), 156 (SMPL-H) or 165 (SMPL-X).
    pub stride: usize,
    /// [F * 3] root translation (`trans`), metres, in the file's world.
    pub trans: &'a [f64],
    pub fps: f32,
    /// Whether the file's world is Z up (converted to Y up here).
    pub z_up: bool,
    pub betas: Option<Vec<f32>>,
    pub gender: Option<Gender>,
}

/// Build a [`Motion`] on [`smpl24_skeleton`] from SMPL-family pose vectors.
///
/// The first 22 joints are the SMPL body joints in every family; SMPL's joints 22/23 (hands) exist only
/// in 72-value poses (SMPL-H/X put finger joints there, which the body rig does not use), so they stay
/// at rest otherwise. The root position is SMPL's `trans` (the model adds its pelvis rest position,
/// a constant that retargeting onto another body does not need).
pub fn motion_from_smpl(p: SmplPoses<'_>) -> Result<Motion, MotionError> {
    use super::At;
    let stride = p.stride;
    if !matches!(stride, 72 | 156 | 165) {
        return Err(MotionError::invalid(
            p.path,
            At::default(),
            p.field,
            format!("expected 72, 156 or 165 values per frame, found {stride}"),
        ));
    }
    if p.poses.is_empty() || !p.poses.len().is_multiple_of(stride) {
        return Err(MotionError::invalid(
            p.path,
            At::default(),
            p.field,
            format!(
                "{} values is not a whole number of {stride}-value frames",
                p.poses.len()
            ),
        ));
    }
    let frames = p.poses.len() / stride;
    if p.trans.len() != frames * 3 {
        return Err(MotionError::invalid(
            p.path,
            At::default(),
            "trans",
            format!("expected {frames}×3 values to match the poses, found {}", p.trans.len()),
        ));
    }
    let used = if stride == 72 { 24 } else { 22 };
    let up = if p.z_up { z_up_to_y_up() } else { Quat::IDENTITY };
    let mut rotations = Vec::with_capacity(frames * 24);
    let mut root = Vec::with_capacity(frames);
    for f in 0..frames {
        let row = &p.poses[f * stride..(f + 1) * stride];
        for j in 0..24 {
            let q = if j < used {
                let a = &row[j * 3..j * 3 + 3];
                if a.iter().any(|x| !x.is_finite()) {
                    return Err(MotionError::invalid(
                        p.path,
                        At {
                            line: None,
                            frame: Some(f),
                        },
                        format!("{} (joint `{}`)", p.field, SMPL24_NAMES[j]),
                        "is not finite",
                    ));
                }
                quat_from_axis_angle(Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32))
            } else {
                Quat::IDENTITY
            };
            // Only the root carries the world: its rotation is premultiplied by the up-axis change.
            rotations.push(if j == 0 { (up * q).normalize() } else { q });
        }
        let t = &p.trans[f * 3..f * 3 + 3];
        if t.iter().any(|x| !x.is_finite()) {
            return Err(MotionError::invalid(
                p.path,
                At {
                    line: None,
                    frame: Some(f),
                },
                "trans",
                "is not finite",
            ));
        }
        root.push(up * Vec3::new(t[0] as f32, t[1] as f32, t[2] as f32));
    }
    let m = Motion {
        source: p.path.to_path_buf(),
        fps: p.fps,
        skeleton: smpl24_skeleton(),
        root_translation: root,
        rotations,
        translations: None,
        betas: p.betas,
        gender: p.gender,
    };
    m.validate()?;
    Ok(m)
}
