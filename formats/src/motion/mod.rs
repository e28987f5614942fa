//! Motion input: one [`Motion`] type that every reader produces, whatever the file.
//!
//! A motion is a frame rate plus, per frame, the root joint's world position and every joint's local
//! rotation on a named skeleton with rest offsets. Internal units: metres, Y up, right-handed, seconds
//! (DESIGN.md §1); each reader converts at its boundary (AMASS and CLOTH3D are Z up, BVH is often in
//! centimetres). Retargeting onto a body rig lives in drape-body: this module knows no body.
//!
//! Forward kinematics convention (the BVH one, which also covers glTF's rest rotations):
//! `G[j] = G[parent] · T(offset[j]) · R[f, j]` for joints, `G[root] = T(root_translation[f]) · R[f, root]`,
//! where `R` is the full local rotation (it equals `rest_rotations[j]` in the rest pose).

pub mod amass;
pub mod bvh;
pub mod cloth3d;
pub mod deepmimic;
pub mod gltf;
pub mod mat5;
pub mod smpl;

use std::fmt;
use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};

/// Which naming family a skeleton's joints come from; selects the retargeting name map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SkeletonKind {
    /// The 24 SMPL joints (`pelvis`, `left_hip`, ...), from AMASS or CLOTH3D.
    Smpl24,
    /// CMU mocap naming (`Hips`, `LHipJoint`, `LeftUpLeg`, `LowerBack`, ...).
    Cmu,
    /// Mixamo naming (`mixamorig:Hips`, `Spine`, `Spine1`, `Spine2`, ...).
    Mixamo,
    /// The DeepMimic / pybullet humanoid (`root`, `chest`, `neck`, `right_hip`, ...).
    DeepMimic,
    /// Anything else: retargeting tries all maps by name.
    Other,
}

impl SkeletonKind {
    /// Guess the family from joint names (namespace prefixes such as `mixamorig:` are ignored).
    pub fn detect(names: &[String]) -> SkeletonKind {
        let has = |n: &str| names.iter().any(|x| strip_namespace(x).eq_ignore_ascii_case(n));
        if names.iter().any(|n| n.to_ascii_lowercase().starts_with("mixamorig")) || (has("Spine2") && has("Hips")) {
            SkeletonKind::Mixamo
        } else if has("LHipJoint") || has("LowerBack") {
            SkeletonKind::Cmu
        } else if has("pelvis") && has("left_collar") {
            SkeletonKind::Smpl24
        } else if has("root") && has("chest") && has("right_hip") {
            SkeletonKind::DeepMimic
        } else {
            SkeletonKind::Other
        }
    }
}

/// Drop a `namespace:` prefix (Mixamo's `mixamorig:`, Maya namespaces).
pub fn strip_namespace(name: &str) -> &str {
    name.rsplit(':').next().unwrap_or(name)
}

/// A named joint hierarchy in its rest pose. Joints are in topological order: `parents[j] < j`.
#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    pub kind: SkeletonKind,
    /// [J] joint names as the file spells them.
    pub names: Vec<String>,
    /// [J] parent index; `None` only for joint 0, the root.
    pub parents: Vec<Option<usize>>,
    /// [J] rest translation from the parent joint in the parent's frame, metres; the root's is its rest
    /// world position.
    pub offsets: Vec<Vec3>,
    /// [J] rest local rotation (identity for BVH, DeepMimic and SMPL; glTF nodes carry one).
    pub rest_rotations: Vec<Quat>,
    /// [J] the tip of a leaf bone in the joint's frame (BVH `End Site`), metres, where known.
    pub end_offsets: Vec<Option<Vec3>>,
}

impl Skeleton {
    pub fn len(&self) -> usize {
        self.names.len()
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Index of a joint by exact name, or by name without namespace, case-insensitively.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name).or_else(|| {
            self.names
                .iter()
                .position(|n| strip_namespace(n).eq_ignore_ascii_case(strip_namespace(name)))
        })
    }

    /// World (rotation, position) of each joint for the given local rotations and root position.
    /// `rotations`: [J]; `translations`: optional [J] local translations replacing `offsets`.
    pub fn forward(&self, root: Vec3, rotations: &[Quat], translations: Option<&[Vec3]>) -> Vec<(Quat, Vec3)> {
        let mut out: Vec<(Quat, Vec3)> = Vec::with_capacity(self.len());
        for j in 0..self.len() {
            let local_t = translations.map_or(self.offsets[j], |t| t[j]);
            let g = match self.parents[j] {
                None => (rotations[j], root),
                Some(p) => {
                    let (pr, pt) = out[p];
                    (pr * rotations[j], pt + pr * local_t)
                }
            };
            out.push(g);
        }
        out
    }

    /// World (rotation, position) of each joint in the rest pose, the root at its rest offset.
    pub fn rest_world(&self) -> Vec<(Quat, Vec3)> {
        self.forward(self.offsets[0], &self.rest_rotations, None)
    }
}

/// Body gender where the file states one (AMASS, CLOTH3D).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Gender {
    Female,
    Male,
    Neutral,
}

impl Gender {
    pub fn parse(s: &str) -> Option<Gender> {
        match s.trim().trim_matches('\0').to_ascii_lowercase().as_str() {
            "female" | "f" => Some(Gender::Female),
            "male" | "m" => Some(Gender::Male),
            "neutral" | "n" => Some(Gender::Neutral),
            _ => None,
        }
    }
}

/// A motion sequence on a named skeleton, in metres, Y up.
#[derive(Clone, Debug)]
pub struct Motion {
    /// The file it came from (named in every error).
    pub source: PathBuf,
    /// Frames per second, finite and > 0.
    pub fps: f32,
    pub skeleton: Skeleton,
    /// [F] world position of the root joint, metres.
    pub root_translation: Vec<Vec3>,
    /// [F * J] local joint rotations, frame-major (`rotations[f * J + j]`), unit quaternions.
    pub rotations: Vec<Quat>,
    /// [F * J] local joint translations where the file animates them (BVH position channels on
    /// non-root joints); `None` means the rest offsets.
    pub translations: Option<Vec<Vec3>>,
    /// Body shape coefficients where the file has them (AMASS `betas`, CLOTH3D `shape`).
    pub betas: Option<Vec<f32>>,
    pub gender: Option<Gender>,
}

impl Motion {
    pub fn frames(&self) -> usize {
        self.root_translation.len()
    }

    pub fn joints(&self) -> usize {
        self.skeleton.len()
    }

    /// [J] local rotations of frame `f`.
    pub fn frame_rotations(&self, f: usize) -> &[Quat] {
        let j = self.joints();
        &self.rotations[f * j..(f + 1) * j]
    }

    /// [J] local translations of frame `f`, if animated.
    pub fn frame_translations(&self, f: usize) -> Option<&[Vec3]> {
        let j = self.joints();
        self.translations.as_ref().map(|t| &t[f * j..(f + 1) * j])
    }

    /// World (rotation, position) of each joint at frame `f`.
    pub fn world(&self, f: usize) -> Vec<(Quat, Vec3)> {
        self.skeleton.forward(
            self.root_translation[f],
            self.frame_rotations(f),
            self.frame_translations(f),
        )
    }

    /// Check the invariants every consumer relies on; readers call it last, so a bad value is reported
    /// with the file, frame and field instead of surfacing as NaN vertices later.
    pub fn validate(&self) -> Result<(), MotionError> {
        let err = |frame: Option<usize>, field: &str, message: String| MotionError::Invalid {
            path: self.source.clone(),
            at: At { line: None, frame },
            field: field.to_string(),
            message,
        };
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(err(
                None,
                "frame rate",
                format!("must be finite and > 0, got {}", self.fps),
            ));
        }
        let s = &self.skeleton;
        let j = s.len();
        if j == 0 {
            return Err(err(None, "skeleton", "has no joints".into()));
        }
        if s.parents.len() != j || s.offsets.len() != j || s.rest_rotations.len() != j || s.end_offsets.len() != j {
            return Err(err(None, "skeleton", "per-joint arrays differ in length".into()));
        }
        for (i, p) in s.parents.iter().enumerate() {
            match (i, p) {
                (0, None) => {}
                (0, Some(_)) => return Err(err(None, "skeleton", "joint 0 must be the root".into())),
                (_, Some(p)) if *p < i => {}
                _ => {
                    return Err(err(
                        None,
                        "skeleton",
                        format!("joint `{}` has a bad parent", s.names[i]),
                    ));
                }
            }
            if !finite3(s.offsets[i]) || !s.rest_rotations[i].is_finite() {
                return Err(err(
                    None,
                    &format!("offset of joint `{}`", s.names[i]),
                    "is not finite".into(),
                ));
            }
        }
        let f = self.frames();
        if f == 0 {
            return Err(err(None, "frames", "the motion has no frames".into()));
        }
        if self.rotations.len() != f * j {
            return Err(err(
                None,
                "rotations",
                format!("expected {} values, found {}", f * j, self.rotations.len()),
            ));
        }
        if let Some(t) = &self.translations
            && t.len() != f * j
        {
            return Err(err(
                None,
                "translations",
                format!("expected {} values, found {}", f * j, t.len()),
            ));
        }
        for fi in 0..f {
            let root = self.root_translation[fi];
            if !finite3(root) {
                return Err(err(Some(fi), "root translation", "is not finite".into()));
            }
            if root.abs().max_element() > MAX_ROOT_TRANSLATION_M {
                return Err(err(
                    Some(fi),
                    "root translation",
                    format!(
                        "{root} m is more than {MAX_ROOT_TRANSLATION_M} m from the origin (the wrong units, or a damaged file)"
                    ),
                ));
            }
            for (ji, q) in self.frame_rotations(fi).iter().enumerate() {
                if !q.is_finite() || (q.length() - 1.0).abs() > 1e-3 {
                    return Err(err(
                        Some(fi),
                        &format!("rotation of joint `{}`", s.names[ji]),
                        format!("{q} is not a unit quaternion"),
                    ));
                }
            }
            if let Some(t) = self.frame_translations(fi)
                && let Some(ji) = t
                    .iter()
                    .position(|v| !finite3(*v) || v.abs().max_element() > MAX_JOINT_TRANSLATION_M)
            {
                return Err(err(
                    Some(fi),
                    &format!("translation of joint `{}`", s.names[ji]),
                    format!("{} is not a finite offset within {MAX_JOINT_TRANSLATION_M} m", t[ji]),
                ));
            }
        }
        if let Some(b) = &self.betas
            && let Some(i) = b.iter().position(|x| !x.is_finite())
        {
            return Err(err(None, &format!("betas[{i}]"), "is not finite".into()));
        }
        Ok(())
    }
}

/// How far from the origin a root may go (m): f32 positions keep millimetres to about 16 km, and a
/// root 10^30 m away (a damaged GLB key) made caches of nothing but overflow.
pub const MAX_ROOT_TRANSLATION_M: f32 = 1.0e4;

/// How far a joint may be from its parent (m): a skeleton is a couple of metres across.
pub const MAX_JOINT_TRANSLATION_M: f32 = 100.0;

fn finite3(v: Vec3) -> bool {
    v.is_finite()
}

/// Where in a file an error is: a line for text formats, a frame where one applies.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct At {
    pub line: Option<usize>,
    pub frame: Option<usize>,
}

impl fmt::Display for At {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(l) = self.line {
            write!(f, "line {l}, ")?;
        }
        if let Some(fr) = self.frame {
            write!(f, "frame {fr}, ")?;
        }
        Ok(())
    }
}

/// Why a motion file could not be read. Every variant names the file; `Invalid` also the frame (or line)
/// and the field.
#[derive(Debug, thiserror::Error)]
pub enum MotionError {
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {at}field `{field}`: {message}", path.display())]
    Invalid {
        path: PathBuf,
        at: At,
        field: String,
        message: String,
    },
    #[error("{}: unsupported motion format (known: .npz AMASS, .bvh, DeepMimic .txt/.json, .gltf/.glb, CLOTH3D info.mat)", path.display())]
    UnknownFormat { path: PathBuf },
}

impl MotionError {
    pub(crate) fn invalid(path: &Path, at: At, field: impl Into<String>, message: impl Into<String>) -> MotionError {
        MotionError::Invalid {
            path: path.to_path_buf(),
            at,
            field: field.into(),
            message: message.into(),
        }
    }

    pub(crate) fn io(path: &Path, source: std::io::Error) -> MotionError {
        MotionError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// The frame rates video and DCC tools use: whole rates and the NTSC ones (24000/1001, ...).
const STANDARD_RATES: [f64; 15] = [
    24000.0 / 1001.0,
    24.0,
    25.0,
    30000.0 / 1001.0,
    30.0,
    48.0,
    50.0,
    60000.0 / 1001.0,
    60.0,
    72.0,
    90.0,
    96.0,
    100.0,
    120.0,
    240.0,
];

/// A motion's rate as the caches should state it: the nearest standard rate when within 0.5 % (a
/// frame time stored rounded, as DeepMimic's 0.0333 s, reads as 30.03 fps: it means 30), else the
/// rate as given.
pub fn standard_rate(fps: f64) -> f64 {
    STANDARD_RATES
        .iter()
        .copied()
        .map(|r| (r, (fps - r).abs() / r))
        .filter(|&(_, d)| d < 0.005)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(fps, |(r, _)| r)
}

/// `m` sampled at `fps` over the same time span: frame i is time i / fps; root and joint translations
/// interpolate linearly, rotations by slerp between the two source frames around it. The last frame
/// is the last whole step within the span (a 2 s clip at 30 fps has 61 frames, at 24 fps 49).
pub fn resample(m: &Motion, fps: f64) -> Motion {
    // The rate the file means (DeepMimic's 0.0333 s is 30 fps): else 30 → 60 would drift a frame.
    let src = standard_rate(m.fps as f64);
    let n = m.frames();
    let j = m.joints();
    let span = n.saturating_sub(1) as f64 / src; // seconds
    let out_n = if n == 0 {
        0
    } else {
        (span * fps + 1e-6).floor() as usize + 1
    };
    // Source frame pair and weight of output frame i.
    let at = |i: usize| -> (usize, usize, f32) {
        let s = i as f64 / fps * src;
        let f0 = (s.floor() as usize).min(n - 1);
        let f1 = (f0 + 1).min(n - 1);
        (f0, f1, (s - f0 as f64).clamp(0.0, 1.0) as f32)
    };
    let mut root = Vec::with_capacity(out_n);
    let mut rot = Vec::with_capacity(out_n * j);
    let mut tr = m.translations.as_ref().map(|_| Vec::with_capacity(out_n * j));
    for i in 0..out_n {
        let (a, b, w) = at(i);
        root.push(m.root_translation[a].lerp(m.root_translation[b], w));
        for k in 0..j {
            rot.push(m.rotations[a * j + k].slerp(m.rotations[b * j + k], w).normalize());
        }
        if let (Some(out), Some(t)) = (tr.as_mut(), m.translations.as_ref()) {
            for k in 0..j {
                out.push(t[a * j + k].lerp(t[b * j + k], w));
            }
        }
    }
    Motion {
        source: m.source.clone(),
        fps: fps as f32,
        skeleton: m.skeleton.clone(),
        root_translation: root,
        rotations: rot,
        translations: tr,
        betas: m.betas.clone(),
        gender: m.gender,
    }
}

/// Read any supported motion file, choosing the reader by extension (and content for `.txt`/`.json`).
pub fn read_motion(path: &Path) -> Result<Motion, MotionError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "npz" => amass::read(path),
        "bvh" => bvh::read(path, &bvh::BvhOptions::default()),
        "txt" | "json" => deepmimic::read(path),
        "gltf" | "glb" => gltf::read(path, &gltf::GltfOptions::default()),
        "mat" => cloth3d::read(path),
        _ => Err(MotionError::UnknownFormat {
            path: path.to_path_buf(),
        }),
    }
}

/// Read a whole file, naming it in the error.
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>, MotionError> {
    crate::limits::read_limited(path, "motion file", crate::limits::MOTION_BYTES).map_err(|e| MotionError::io(path, e))
}

/// A unit quaternion from an axis-angle vector (radians), as SMPL stores poses.
pub fn quat_from_axis_angle(v: Vec3) -> Quat {
    let angle = v.length();
    if angle < 1e-12 {
        Quat::IDENTITY
    } else {
        Quat::from_axis_angle(v / angle, angle)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounded_frame_times_read_as_the_standard_rate() {
        // DeepMimic's 0.0333 s and 0.016667 s, an NTSC rate stored to 5 digits, and rates near none.
        assert_eq!(standard_rate((1.0f32 / 0.0333) as f64), 30.0);
        assert_eq!(standard_rate((1.0f32 / 0.016667) as f64), 60.0);
        assert_eq!(standard_rate(1.0 / 0.033367), 30000.0 / 1001.0);
        assert_eq!(standard_rate(23.976), 24000.0 / 1001.0);
        assert_eq!(standard_rate(25.0), 25.0);
        assert_eq!(standard_rate(33.0), 33.0);
        assert_eq!(standard_rate(12.5), 12.5);
    }

    fn two_joint() -> Skeleton {
        Skeleton {
            kind: SkeletonKind::Other,
            names: vec!["a".into(), "b".into()],
            parents: vec![None, Some(0)],
            offsets: vec![Vec3::ZERO, Vec3::new(0.0, 1.0, 0.0)],
            rest_rotations: vec![Quat::IDENTITY; 2],
            end_offsets: vec![None, Some(Vec3::X)],
        }
    }

    #[test]
    fn forward_rotates_children_about_parents() {
        let s = two_joint();
        // Root turned 90° about Z: the child's +Y offset points to −X.
        let g = s.forward(
            Vec3::new(1.0, 0.0, 0.0),
            &[Quat::from_rotation_z(std::f32::consts::FRAC_PI_2), Quat::IDENTITY],
            None,
        );
        assert!((g[1].1 - Vec3::new(0.0, 0.0, 0.0)).length() < 1e-6, "{:?}", g[1].1);
    }

    #[test]
    fn resampling_follows_linear_and_constant_speed_motion() {
        // 31 frames at 30 fps (1 s): the root moves at 0.6 m/s along x, joint b turns 90°/s about Z.
        let n = 31;
        let m = Motion {
            source: "x.bvh".into(),
            fps: 30.0,
            skeleton: two_joint(),
            root_translation: (0..n).map(|f| Vec3::new(0.6 * f as f32 / 30.0, 0.9, 0.0)).collect(),
            rotations: (0..n)
                .flat_map(|f| {
                    [
                        Quat::IDENTITY,
                        Quat::from_rotation_z(std::f32::consts::FRAC_PI_2 * f as f32 / 30.0),
                    ]
                })
                .collect(),
            translations: None,
            betas: None,
            gender: None,
        };
        for fps in [24.0, 60.0, 25.0] {
            let r = resample(&m, fps);
            assert_eq!(r.fps as f64, fps);
            assert_eq!(r.frames(), fps as usize + 1, "1 s at {fps} fps");
            for i in 0..r.frames() {
                let t = i as f32 / fps as f32;
                assert!((r.root_translation[i].x - 0.6 * t).abs() < 1e-5, "{fps} fps frame {i}");
                let want = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2 * t);
                // Compared by what they do to a vector (a quaternion's angle_between is acos-limited).
                let e = (r.rotations[2 * i + 1] * Vec3::X - want * Vec3::X).length();
                assert!(e < 1e-5, "{fps} fps frame {i}: {e}");
            }
        }
        // The same rate is the same motion.
        let same = resample(&m, 30.0);
        assert_eq!(same.root_translation, m.root_translation);
    }

    #[test]
    fn validate_names_frame_and_field() {
        let m = Motion {
            source: "x.bvh".into(),
            fps: 30.0,
            skeleton: two_joint(),
            root_translation: vec![Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 0.0)],
            rotations: vec![Quat::IDENTITY; 4],
            translations: None,
            betas: None,
            gender: None,
        };
        let e = m.validate().unwrap_err().to_string();
        assert!(
            e.contains("x.bvh") && e.contains("frame 1") && e.contains("root translation"),
            "{e}"
        );
        let m0 = Motion { fps: 0.0, ..m.clone() };
        assert!(m0.validate().unwrap_err().to_string().contains("frame rate"));
    }

    /// Positions beyond what a body can be: a root past 10 km (f32 loses millimetres beyond ~16 km),
    /// a joint offset past 100 m; within them the motion is sound.
    #[test]
    fn validate_bounds_root_and_joint_translations() {
        let at = |root: Vec3, joint: Vec3| Motion {
            source: "x.glb".into(),
            fps: 30.0,
            skeleton: two_joint(),
            root_translation: vec![Vec3::ZERO, root],
            rotations: vec![Quat::IDENTITY; 4],
            translations: Some(vec![Vec3::ZERO, joint, Vec3::ZERO, joint]),
            betas: None,
            gender: None,
        };
        let ok = Vec3::new(0.0, 0.1, 0.0);
        assert!(at(Vec3::new(-9_999.0, 1.0, 9_999.0), ok).validate().is_ok());
        for root in [Vec3::new(10_001.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -1e30)] {
            let e = at(root, ok).validate().unwrap_err().to_string();
            assert!(
                e.contains("frame 1") && e.contains("root translation") && e.contains("from the origin"),
                "{e}"
            );
        }
        assert!(at(Vec3::ZERO, Vec3::new(0.0, 99.0, 0.0)).validate().is_ok());
        let e = at(Vec3::ZERO, Vec3::new(0.0, -101.0, 0.0))
            .validate()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("frame 0") && e.contains("translation of joint") && e.contains("within 100 m"),
            "{e}"
        );
    }

    #[test]
    fn detects_families() {
        let n = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            SkeletonKind::detect(&n(&["Hips", "LHipJoint", "LeftUpLeg"])),
            SkeletonKind::Cmu
        );
        assert_eq!(
            SkeletonKind::detect(&n(&["mixamorig:Hips", "mixamorig:Spine"])),
            SkeletonKind::Mixamo
        );
        assert_eq!(
            SkeletonKind::detect(&n(&["pelvis", "left_collar"])),
            SkeletonKind::Smpl24
        );
        assert_eq!(
            SkeletonKind::detect(&n(&["root", "chest", "right_hip"])),
            SkeletonKind::DeepMimic
        );
    }
}
