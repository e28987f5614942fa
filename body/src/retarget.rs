//! Retargeting a [`Motion`] onto the body's rig.
//!
//! Name maps (target joint of the cmu_mb rig ← source joint), one per source family; target joints
//! a family lacks follow their parent rigidly:
//!
//! | cmu_mb | SMPL-24 | CMU | Mixamo | DeepMimic |
//! |---|---|---|---|---|
//! | Hips | pelvis | Hips | Hips | root |
//! | LowerBack | spine1 | LowerBack | Spine | – |
//! | Spine | spine2 | Spine | Spine1 | chest |
//! | Spine1 | spine3 | Spine1 | Spine2 | – |
//! | Neck | neck | Neck | Neck | neck |
//! | Neck1 | – | Neck1 | – | – |
//! | Head | head | Head | Head | – |
//! | L/RHipJoint | – | L/RHipJoint | – | – |
//! | Left/RightUpLeg | left/right_hip | same | same | left/right_hip |
//! | Left/RightLeg | left/right_knee | same | same | left/right_knee |
//! | Left/RightFoot | left/right_ankle | same | same | left/right_ankle |
//! | Left/RightToeBase | left/right_foot | same | same | – |
//! | Left/RightShoulder | left/right_collar | same | same | – |
//! | Left/RightArm | left/right_shoulder | same | same | left/right_shoulder |
//! | Left/RightForeArm | left/right_elbow | same | same | left/right_elbow |
//! | Left/RightHand | left/right_wrist | same | same | – |
//! | Left/RightFingerBase | left/right_hand | same | – | – |
//! | LeftHandFinger1, LThumb, … | – | same | – | – |
//!
//! Rest-pose differences: for a mapped joint, `G_t = D_s · S`, where `D_s = G_s · G_s,rest⁻¹` is the source
//! bone's world rotation away from its rest pose and `S` turns the target's rest bone onto the source's
//! rest bone (a yaw that aligns the facing, from the hips' left-right axis, then the shortest swing of
//! the bone direction). So a source in its rest pose — T-pose, A-pose or arms down — puts the body in
//! that same pose, and T-pose and A-pose sources of one motion give the same world pose. Root motion is
//! scaled by the ratio of leg lengths so the feet keep to the floor.

use std::path::PathBuf;

use drape_formats::motion::{Motion, Skeleton, SkeletonKind, strip_namespace};
use glam::{Quat, Vec3};

use crate::model::BodyModel;
use crate::skin::BodyPose;

#[derive(Debug, thiserror::Error)]
pub enum RetargetError {
    #[error("{}: cannot retarget onto `{body}`: the skeleton lacks {missing} (joints found: {found})", path.display())]
    MissingJoints {
        path: PathBuf,
        body: String,
        missing: String,
        found: String,
    },
}

const SIDES: [(&str, &str, &str, &str); 2] = [("Left", "left", "L", "l"), ("Right", "right", "R", "r")];

/// (target, source) pairs for a family.
pub fn name_map(kind: SkeletonKind) -> Vec<(String, String)> {
    let mut m: Vec<(String, String)> = vec![];
    let mut add = |t: &str, s: &str| m.push((t.to_string(), s.to_string()));
    match kind {
        SkeletonKind::Smpl24 => {
            for (t, s) in [
                ("Hips", "pelvis"),
                ("LowerBack", "spine1"),
                ("Spine", "spine2"),
                ("Spine1", "spine3"),
                ("Neck", "neck"),
                ("Head", "head"),
            ] {
                add(t, s);
            }
            for (tc, sl, _, _) in SIDES {
                for (t, s) in [
                    ("UpLeg", "hip"),
                    ("Leg", "knee"),
                    ("Foot", "ankle"),
                    ("ToeBase", "foot"),
                    ("Shoulder", "collar"),
                    ("Arm", "shoulder"),
                    ("ForeArm", "elbow"),
                    ("Hand", "wrist"),
                    ("FingerBase", "hand"),
                ] {
                    add(&format!("{tc}{t}"), &format!("{sl}_{s}"));
                }
            }
        }
        SkeletonKind::Cmu | SkeletonKind::Other => {
            for n in ["Hips", "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head"] {
                add(n, n);
            }
            for (tc, _, short, _) in SIDES {
                add(&format!("{short}HipJoint"), &format!("{short}HipJoint"));
                add(&format!("{short}Thumb"), &format!("{short}Thumb"));
                for t in [
                    "UpLeg",
                    "Leg",
                    "Foot",
                    "ToeBase",
                    "Shoulder",
                    "Arm",
                    "ForeArm",
                    "Hand",
                    "FingerBase",
                    "HandFinger1",
                ] {
                    add(&format!("{tc}{t}"), &format!("{tc}{t}"));
                }
            }
        }
        SkeletonKind::Mixamo => {
            for (t, s) in [
                ("Hips", "Hips"),
                ("LowerBack", "Spine"),
                ("Spine", "Spine1"),
                ("Spine1", "Spine2"),
                ("Neck", "Neck"),
                ("Head", "Head"),
            ] {
                add(t, s);
            }
            for (tc, _, _, _) in SIDES {
                for t in ["UpLeg", "Leg", "Foot", "ToeBase", "Shoulder", "Arm", "ForeArm", "Hand"] {
                    add(&format!("{tc}{t}"), &format!("{tc}{t}"));
                }
            }
        }
        SkeletonKind::DeepMimic => {
            add("Hips", "root");
            add("Spine", "chest");
            add("Neck", "neck");
            for (tc, sl, _, _) in SIDES {
                for (t, s) in [
                    ("UpLeg", "hip"),
                    ("Leg", "knee"),
                    ("Foot", "ankle"),
                    ("Arm", "shoulder"),
                    ("ForeArm", "elbow"),
                ] {
                    add(&format!("{tc}{t}"), &format!("{sl}_{s}"));
                }
            }
        }
    }
    m
}

/// Target joints every source must provide.
const REQUIRED: [&str; 9] = [
    "Hips",
    "LeftUpLeg",
    "RightUpLeg",
    "LeftLeg",
    "RightLeg",
    "LeftArm",
    "RightArm",
    "LeftForeArm",
    "RightForeArm",
];

fn find_source(s: &Skeleton, name: &str) -> Option<usize> {
    s.names
        .iter()
        .position(|n| strip_namespace(n).eq_ignore_ascii_case(name))
}

fn is_descendant(s: &Skeleton, mut c: usize, a: usize) -> bool {
    while let Some(p) = s.parents[c] {
        if p == a {
            return true;
        }
        c = p;
    }
    false
}

/// The shortest rotation taking direction `a` to direction `b` (both non-zero).
fn arc(a: Vec3, b: Vec3) -> Quat {
    if a.length_squared() < 1e-12 || b.length_squared() < 1e-12 {
        return Quat::IDENTITY;
    }
    Quat::from_rotation_arc(a.normalize(), b.normalize())
}

/// A prepared mapping from one source skeleton onto one shaped body.
#[derive(Clone, Debug)]
pub struct Retargeter {
    /// [Jt] source joint driving each target joint.
    pub map: Vec<Option<usize>>,
    /// [Jt] rest correction S (target rest bone → source rest bone), world.
    correction: Vec<Quat>,
    /// [Js] inverse rest world rotation of each source joint.
    source_rest_inv: Vec<Quat>,
    parents: Vec<Option<usize>>,
    /// Source root motion → target root motion.
    pub scale: f32,
    target_root: Vec3,
    /// Source joints no target joint uses (fingers, props, ...).
    pub unused_source: Vec<String>,
}

impl Retargeter {
    pub fn new(model: &BodyModel, betas: &[f32], motion: &Motion) -> Result<Retargeter, RetargetError> {
        let src = &motion.skeleton;
        let kind = if src.kind == SkeletonKind::Other {
            SkeletonKind::detect(&src.names)
        } else {
            src.kind
        };
        let pairs = name_map(kind);
        let jt = model.num_joints();
        let map: Vec<Option<usize>> = (0..jt)
            .map(|t| {
                pairs
                    .iter()
                    .find(|(tn, _)| *tn == model.joint_names[t])
                    .and_then(|(_, sn)| find_source(src, sn))
            })
            .collect();
        let missing: Vec<&str> = REQUIRED
            .iter()
            .copied()
            .filter(|n| model.joint(n).is_none_or(|t| map[t].is_none()))
            .collect();
        if !missing.is_empty() {
            let want: Vec<String> = missing
                .iter()
                .map(|t| {
                    pairs
                        .iter()
                        .find(|(tn, _)| tn == t)
                        .map_or(t.to_string(), |(_, s)| format!("`{s}` (for {t})"))
                })
                .collect();
            return Err(RetargetError::MissingJoints {
                path: motion.source.clone(),
                body: model.name.clone(),
                missing: want.join(", "),
                found: src.names.join(", "),
            });
        }
        let tj = model.joints(betas);
        // Bone tails are stored for the β = 0 template; their direction from that template's joints.
        let tj0 = model.joints(&[]);
        let srest = src.rest_world();
        let src_pos = |s: usize| srest[s].1;
        let t_idx = |n: &str| model.joint(n).expect("required joint");
        // Facing: yaw taking the target's hips left-right axis onto the source's.
        let flat = |v: Vec3| Vec3::new(v.x, 0.0, v.z);
        let (tl, tr) = (t_idx("LeftUpLeg"), t_idx("RightUpLeg"));
        let (sl, sr) = (map[tl].unwrap(), map[tr].unwrap());
        let yaw = arc(flat(tj[tl] - tj[tr]), flat(src_pos(sl) - src_pos(sr)));
        let children = |j: usize| -> Vec<usize> { (0..jt).filter(|&c| model.parents[c] == Some(j)).collect() };
        let mut correction = vec![yaw; jt];
        for t in 0..jt {
            let Some(s) = map[t] else { continue };
            // First mapped descendants whose source joints descend from s: candidate bone ends.
            let mut cands = vec![];
            let mut queue = children(t);
            while let Some(c) = queue.pop() {
                match map[c] {
                    Some(sc) if is_descendant(src, sc, s) => cands.push((c, sc)),
                    _ => queue.extend(children(c)),
                }
            }
            // Several (hips, chest): the bone along the midline, the spine.
            let pick = cands.into_iter().min_by(|a, b| {
                (tj[a.0] - tj[t])
                    .normalize_or_zero()
                    .x
                    .abs()
                    .total_cmp(&(tj[b.0] - tj[t]).normalize_or_zero().x.abs())
            });
            let dirs = match pick {
                Some((c, sc)) => Some((tj[c] - tj[t], src_pos(sc) - src_pos(s))),
                None => match (&model.bone_tails, src.end_offsets[s]) {
                    (Some(tails), Some(e)) => Some((tails[t] - tj0[t], srest[s].0 * e)),
                    _ => None,
                },
            };
            if let Some((dt, ds)) = dirs {
                correction[t] = arc(yaw * dt, ds) * yaw;
            }
        }
        let leg = |a: Vec3, b: Vec3, c: Vec3| a.distance(b) + b.distance(c);
        let (tk, ta) = (model.joint("LeftLeg"), model.joint("LeftFoot"));
        let scale = match (tk, ta) {
            (Some(tk), Some(ta)) if map[tk].is_some() && map[ta].is_some() => {
                let s = leg(src_pos(sl), src_pos(map[tk].unwrap()), src_pos(map[ta].unwrap()));
                let t = leg(tj[tl], tj[tk], tj[ta]);
                if s > 1e-6 { t / s } else { 1.0 }
            }
            _ => 1.0,
        };
        let used: Vec<usize> = map.iter().flatten().copied().collect();
        Ok(Retargeter {
            map,
            correction,
            source_rest_inv: srest.iter().map(|(r, _)| r.inverse()).collect(),
            parents: model.parents.clone(),
            scale,
            target_root: tj[0],
            unused_source: (0..src.len())
                .filter(|s| !used.contains(s))
                .map(|s| src.names[s].clone())
                .collect(),
        })
    }

    /// The body pose for frame `f` of `motion` (the motion this retargeter was built for).
    pub fn pose(&self, motion: &Motion, f: usize) -> BodyPose {
        let world = motion.world(f);
        let jt = self.map.len();
        let mut g = vec![Quat::IDENTITY; jt];
        let mut local = vec![Quat::IDENTITY; jt];
        for t in 0..jt {
            g[t] = match (self.map[t], self.parents[t]) {
                (Some(s), _) => (world[s].0 * self.source_rest_inv[s] * self.correction[t]).normalize(),
                (None, Some(p)) => g[p],
                (None, None) => self.correction[t],
            };
            local[t] = match self.parents[t] {
                Some(p) => (g[p].inverse() * g[t]).normalize(),
                None => g[t],
            };
        }
        let root_src = world[self.map[0].unwrap_or(0)].1;
        BodyPose {
            rotations: local,
            trans: root_src * self.scale - self.target_root,
        }
    }
}

/// Retarget every frame (or `frames`) of a motion onto the body.
pub fn retarget(
    model: &BodyModel,
    betas: &[f32],
    motion: &Motion,
    frames: std::ops::Range<usize>,
) -> Result<Vec<BodyPose>, RetargetError> {
    let r = Retargeter::new(model, betas, motion)?;
    Ok(frames
        .filter(|&f| f < motion.frames())
        .map(|f| r.pose(motion, f))
        .collect())
}
