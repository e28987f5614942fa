//! DeepMimic / pybullet humanoid clips (`humanoid3d_*.txt`, JSON).
//!
//! `{"Loop": "wrap"|"none", "Frames": [[44 numbers], ...]}`; each frame: duration dt (s), root position
//! (3, metres), root rotation (w, x, y, z), then local rotations: chest 4, neck 4, right hip 4, right knee
//! 1 (radians about local Z), right ankle 4, right shoulder 4, right elbow 1, left hip 4, left knee 1,
//! left ankle 4, left shoulder 4, left elbow 1. The humanoid's world is already Y up, metres; it faces
//! +X with its right side on +Z and stands with the arms hanging at zero rotation. The reader keeps
//! that frame: retargeting aligns the facing from the skeleton (the hips' left-right axis).

use std::path::Path;

use glam::{Quat, Vec3};
use serde::Deserialize;

use super::{At, Motion, MotionError, Skeleton, SkeletonKind};

/// Joints in the order the frame stores them, with the number of values each takes (4 quaternion,
/// 1 hinge angle about Z).
const LAYOUT: [(&str, usize); 13] = [
    ("root", 0),
    ("chest", 4),
    ("neck", 4),
    ("right_hip", 4),
    ("right_knee", 1),
    ("right_ankle", 4),
    ("right_shoulder", 4),
    ("right_elbow", 1),
    ("left_hip", 4),
    ("left_knee", 1),
    ("left_ankle", 4),
    ("left_shoulder", 4),
    ("left_elbow", 1),
];

/// Values per frame: dt + root position 3 + root rotation 4 + the joints above.
pub const FRAME_LEN: usize = 44;

/// The humanoid3d character's joint offsets (DeepMimic `data/characters/humanoid3d.txt`), metres, in its
/// own frame (+X forward, +Z right).
pub fn humanoid_skeleton() -> Skeleton {
    let names: Vec<String> = LAYOUT.iter().map(|(n, _)| n.to_string()).collect();
    let parents = vec![
        None,
        Some(0),
        Some(1),
        Some(0),
        Some(3),
        Some(4),
        Some(1),
        Some(6),
        Some(0),
        Some(8),
        Some(9),
        Some(1),
        Some(11),
    ];
    let offsets = vec![
        Vec3::ZERO,
        Vec3::new(0.0, 0.236151, 0.0),
        Vec3::new(0.0, 0.223894, 0.0),
        Vec3::new(0.0, 0.0, 0.084887),
        Vec3::new(0.0, -0.421546, 0.0),
        Vec3::new(0.0, -0.40987, 0.0),
        Vec3::new(-0.02405, 0.2435, 0.18311),
        Vec3::new(0.0, -0.274788, 0.0),
        Vec3::new(0.0, 0.0, -0.084887),
        Vec3::new(0.0, -0.421546, 0.0),
        Vec3::new(0.0, -0.40987, 0.0),
        Vec3::new(-0.02405, 0.2435, -0.18311),
        Vec3::new(0.0, -0.274788, 0.0),
    ];
    // Tips of the leaf bones: top of the head, toes (the foot box reaches forward), wrists.
    let mut ends = vec![None; 13];
    ends[2] = Some(Vec3::new(0.0, 0.2, 0.0));
    ends[5] = Some(Vec3::new(0.14, -0.05, 0.0));
    ends[10] = Some(Vec3::new(0.14, -0.05, 0.0));
    ends[7] = Some(Vec3::new(0.0, -0.258947, 0.0));
    ends[12] = Some(Vec3::new(0.0, -0.258947, 0.0));
    Skeleton {
        kind: SkeletonKind::DeepMimic,
        names,
        parents,
        offsets,
        rest_rotations: vec![Quat::IDENTITY; 13],
        end_offsets: ends,
    }
}

#[derive(Deserialize)]
struct Clip {
    #[serde(rename = "Frames")]
    frames: Frames,
}

/// `[[f64; ...]; F]` parsed into one flat array (with each row's length), not a `Vec` per frame: a long
/// clip then costs one allocation, returned to the system when parsing ends, instead of thousands of
/// small ones that stay in the heap and raise the process's peak memory with the clip's length.
struct Frames {
    /// [sum of row lengths] every value, row-major, as f32 (what the motion keeps; a value beyond f32's
    /// range becomes infinite and is refused as not finite).
    values: Vec<f32>,
    /// [F] each row's end in `values`.
    ends: Vec<usize>,
}

impl Frames {
    fn len(&self) -> usize {
        self.ends.len()
    }

    fn is_empty(&self) -> bool {
        self.ends.is_empty()
    }

    fn row(&self, f: usize) -> &[f32] {
        let start = if f == 0 { 0 } else { self.ends[f - 1] };
        &self.values[start..self.ends[f]]
    }
}

impl<'de> Deserialize<'de> for Frames {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Rows;
        struct Row<'a>(&'a mut Vec<f32>);
        impl<'de> serde::de::Visitor<'de> for Rows {
            type Value = Frames;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("an array of frames, each an array of numbers")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Frames, A::Error> {
                let mut out = Frames {
                    values: Vec::with_capacity(seq.size_hint().unwrap_or(0) * FRAME_LEN),
                    ends: Vec::with_capacity(seq.size_hint().unwrap_or(0)),
                };
                while seq.next_element_seed(Row(&mut out.values))?.is_some() {
                    out.ends.push(out.values.len());
                }
                Ok(out)
            }
        }
        impl<'de> serde::de::DeserializeSeed<'de> for Row<'_> {
            type Value = ();
            fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
                d.deserialize_seq(self)
            }
        }
        impl<'de> serde::de::Visitor<'de> for Row<'_> {
            type Value = ();
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a frame: an array of numbers")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
                while let Some(x) = seq.next_element::<f64>()? {
                    self.0.push(x as f32);
                }
                Ok(())
            }
        }
        d.deserialize_seq(Rows)
    }
}

/// Read a DeepMimic clip from a file.
/// Streams the file through the parser (a long clip's text is never held whole in memory).
pub fn read(path: &Path) -> Result<Motion, MotionError> {
    parse(path, &super::read_bytes(path)?)
}

/// Parse a DeepMimic clip from bytes; `path` is only for errors.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<Motion, MotionError> {
    from_clip(path, serde_json::from_slice(bytes))
}

fn from_clip(path: &Path, clip: Result<Clip, serde_json::Error>) -> Result<Motion, MotionError> {
    let clip = clip.map_err(|e| {
        if e.is_io() {
            return MotionError::invalid(path, At::default(), "Frames", format!("reading: {e}"));
        }
        MotionError::invalid(
            path,
            At {
                line: Some(e.line()),
                frame: None,
            },
            "Frames",
            format!("not a DeepMimic clip: {e}"),
        )
    })?;
    if clip.frames.is_empty() {
        return Err(MotionError::invalid(
            path,
            At::default(),
            "Frames",
            "the clip has no frames",
        ));
    }
    let skeleton = humanoid_skeleton();
    let jn = skeleton.len();
    let mut root = Vec::with_capacity(clip.frames.len());
    let mut rotations = Vec::with_capacity(clip.frames.len() * jn);
    let mut dts = Vec::with_capacity(clip.frames.len());
    for f in 0..clip.frames.len() {
        let row = clip.frames.row(f);
        let at = At {
            line: None,
            frame: Some(f),
        };
        if row.len() != FRAME_LEN {
            return Err(MotionError::invalid(
                path,
                at,
                "Frames",
                format!("expected {FRAME_LEN} values, found {}", row.len()),
            ));
        }
        if let Some(i) = row.iter().position(|x| !x.is_finite()) {
            return Err(MotionError::invalid(path, at, field_of(i), "is not finite"));
        }
        dts.push(row[0] as f64);
        root.push(Vec3::new(row[1], row[2], row[3]));
        rotations.push(quat_wxyz(path, at, "root rotation", &row[4..8])?);
        let mut k = 8;
        for (name, n) in &LAYOUT[1..] {
            let q = if *n == 4 {
                quat_wxyz(path, at, name, &row[k..k + 4])?
            } else {
                Quat::from_rotation_z(row[k])
            };
            rotations.push(q);
            k += n;
        }
    }
    // The last frame's dt is often 0 (nothing follows it); the rate comes from the others.
    let mut positive: Vec<f64> = dts.iter().copied().filter(|d| *d > 0.0).collect();
    if positive.is_empty() {
        return Err(MotionError::invalid(
            path,
            At {
                line: None,
                frame: Some(0),
            },
            "dt",
            "every frame lasts 0 s: zero frame rate",
        ));
    }
    positive.sort_by(f64::total_cmp);
    let dt = positive[positive.len() / 2];
    if let Some(f) = dts.iter().position(|d| *d < 0.0) {
        return Err(MotionError::invalid(
            path,
            At {
                line: None,
                frame: Some(f),
            },
            "dt",
            "is negative",
        ));
    }
    let m = Motion {
        source: path.to_path_buf(),
        fps: (1.0 / dt) as f32,
        skeleton,
        root_translation: root,
        rotations,
        translations: None,
        betas: None,
        gender: None,
    };
    m.validate()?;
    Ok(m)
}

/// The field a frame value index belongs to, for error messages.
fn field_of(i: usize) -> &'static str {
    match i {
        0 => "dt",
        1..=3 => "root position",
        4..=7 => "root rotation",
        _ => {
            let mut k = 8;
            for (name, n) in &LAYOUT[1..] {
                if i < k + n {
                    return name;
                }
                k += n;
            }
            "Frames"
        }
    }
}

fn quat_wxyz(path: &Path, at: At, field: &str, v: &[f32]) -> Result<Quat, MotionError> {
    let q = Quat::from_xyzw(v[1], v[2], v[3], v[0]);
    let len = q.length();
    // Clips store rounded quaternions; renormalise, but a zero or wildly off one is corrupt data.
    if !(0.5..=1.5).contains(&len) {
        return Err(MotionError::invalid(
            path,
            at,
            field,
            format!("quaternion (w, x, y, z) = {v:?} is not unit length"),
        ));
    }
    Ok(q / len)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(dt: f64) -> Vec<f64> {
        let mut v = vec![dt, 0.0, 0.85, 0.0, 1.0, 0.0, 0.0, 0.0];
        for (_, n) in &LAYOUT[1..] {
            if *n == 4 {
                v.extend([1.0, 0.0, 0.0, 0.0]);
            } else {
                v.push(0.5);
            }
        }
        v
    }

    fn clip(frames: &[Vec<f64>]) -> Vec<u8> {
        serde_json::to_vec(&serde_json::json!({"Loop": "wrap", "Frames": frames})).unwrap()
    }

    #[test]
    fn parses_layout_and_rate() {
        let m = parse(Path::new("c.txt"), &clip(&[frame(1.0 / 30.0), frame(0.0)])).unwrap();
        assert_eq!(m.frames(), 2);
        assert!((m.fps - 30.0).abs() < 1e-3);
        let knee = m.skeleton.find("right_knee").unwrap();
        assert!((m.frame_rotations(0)[knee].angle_between(Quat::from_rotation_z(0.5))).abs() < 1e-5);
        assert_eq!(m.root_translation[0], Vec3::new(0.0, 0.85, 0.0));
    }

    #[test]
    fn rejects_bad_frames() {
        let mut short = frame(0.03);
        short.pop();
        let e = parse(Path::new("c.txt"), &clip(&[frame(0.03), short]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("frame 1") && e.contains("expected 44"), "{e}");
        let e = parse(Path::new("c.txt"), &clip(&[frame(0.0)])).unwrap_err().to_string();
        assert!(e.contains("zero frame rate"), "{e}");
        let mut zq = frame(0.03);
        zq[4] = 0.0;
        let e = parse(Path::new("c.txt"), &clip(&[zq])).unwrap_err().to_string();
        assert!(e.contains("root rotation"), "{e}");
        assert!(parse(Path::new("c.txt"), b"{\"Frames\": [[1,2").is_err());
    }
}
