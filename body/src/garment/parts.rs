//! Body parts from the skinning weights: which limb a vertex belongs to, and where along it.
//!
//! Parts are the argmax of the skinning weight summed over each part's bones, so they follow any rig
//! that uses the CMU bone names (the default MakeHuman body). Positions along a limb (0 at the limb's
//! root joint, 1 at its end joint) give garments their sleeve and leg lengths for any body shape.

use glam::Vec3;

use crate::model::BodyModel;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Part {
    Torso,
    Head,
    ArmL,
    ArmR,
    HandL,
    HandR,
    LegL,
    LegR,
    FootL,
    FootR,
}

pub const PARTS: [Part; 10] = [
    Part::Torso,
    Part::Head,
    Part::ArmL,
    Part::ArmR,
    Part::HandL,
    Part::HandR,
    Part::LegL,
    Part::LegR,
    Part::FootL,
    Part::FootR,
];

impl Part {
    /// The parts the UV atlas leaves out (DESIGN.md §2: the body without head, hands and feet).
    pub fn in_atlas(self) -> bool {
        !matches!(self, Part::Head | Part::HandL | Part::HandR | Part::FootL | Part::FootR)
    }

    fn index(self) -> usize {
        PARTS.iter().position(|p| *p == self).unwrap_or(0)
    }
}

/// The part a bone belongs to (CMU names; SMPL names as a fallback so a user's SMPL body works too).
pub fn part_of_bone(name: &str) -> Part {
    let n = name.to_ascii_lowercase();
    let left = n.starts_with("left") || n.starts_with('l') && !n.starts_with("lower") || n.starts_with("l_");
    let side = |l: Part, r: Part| if left { l } else { r };
    if n.contains("neck") || n.contains("head") || n.contains("jaw") || n.contains("eye") {
        Part::Head
    } else if n.contains("hand") || n.contains("finger") || n.contains("thumb") || n.contains("wrist") {
        side(Part::HandL, Part::HandR)
    } else if n.contains("forearm")
        || n.contains("elbow")
        || n.ends_with("arm")
        || n.ends_with("shoulder") && n.contains('_')
    {
        side(Part::ArmL, Part::ArmR)
    } else if n.contains("foot") || n.contains("toe") || n.contains("ankle") {
        side(Part::FootL, Part::FootR)
    } else if n.contains("upleg") || n.contains("knee") || n.ends_with("leg") || n.contains("hip") && n.contains('_') {
        side(Part::LegL, Part::LegR)
    } else {
        Part::Torso
    }
}

/// Per-vertex parts and the joints garments are measured from.
#[derive(Clone, Debug)]
pub struct BodyParts {
    /// [V] the part of each vertex.
    pub part: Vec<Part>,
    /// [V, 10] summed skinning weight of each part (columns in [`PARTS`] order).
    pub weight: Vec<[f32; 10]>,
}

impl BodyParts {
    pub fn new(model: &BodyModel) -> BodyParts {
        let bone_part: Vec<Part> = model.joint_names.iter().map(|n| part_of_bone(n)).collect();
        let k = model.skin.per_vertex;
        let mut weight = vec![[0f32; 10]; model.num_vertices()];
        for (v, w) in weight.iter_mut().enumerate() {
            for s in v * k..(v + 1) * k {
                w[bone_part[model.skin.joints[s] as usize].index()] += model.skin.weights[s];
            }
        }
        let part = weight
            .iter()
            .map(|w| PARTS[(0..10).max_by(|&a, &b| w[a].total_cmp(&w[b])).unwrap_or(0)])
            .collect();
        BodyParts { part, weight }
    }
}

/// The joints (rest positions for a shape) the procedural garments and the atlas use.
#[derive(Clone, Copy, Debug)]
pub struct Landmarks {
    pub hips: Vec3,
    pub neck: Vec3,
    /// Shoulder (upper-arm root), wrist; left then right.
    pub shoulder: [Vec3; 2],
    pub elbow: [Vec3; 2],
    pub wrist: [Vec3; 2],
    /// Hip (thigh root), knee, ankle; left then right.
    pub hip: [Vec3; 2],
    pub knee: [Vec3; 2],
    pub ankle: [Vec3; 2],
}

#[derive(Debug, thiserror::Error)]
#[error("body model `{model}` has no joint `{joint}` (garments need the CMU bone names of the default body)")]
pub struct MissingJoint {
    pub model: String,
    pub joint: String,
}

impl Landmarks {
    /// From rest joint positions `joints` [J] of `model`.
    pub fn new(model: &BodyModel, joints: &[Vec3]) -> Result<Landmarks, MissingJoint> {
        let j = |names: &[&str]| -> Result<Vec3, MissingJoint> {
            names
                .iter()
                .find_map(|n| model.joint(n))
                .map(|i| joints[i])
                .ok_or_else(|| MissingJoint {
                    model: model.name.clone(),
                    joint: names[0].to_string(),
                })
        };
        Ok(Landmarks {
            hips: j(&["Hips", "pelvis"])?,
            neck: j(&["Neck", "neck"])?,
            shoulder: [j(&["LeftArm", "left_shoulder"])?, j(&["RightArm", "right_shoulder"])?],
            elbow: [j(&["LeftForeArm", "left_elbow"])?, j(&["RightForeArm", "right_elbow"])?],
            wrist: [j(&["LeftHand", "left_wrist"])?, j(&["RightHand", "right_wrist"])?],
            hip: [j(&["LeftUpLeg", "left_hip"])?, j(&["RightUpLeg", "right_hip"])?],
            knee: [j(&["LeftLeg", "left_knee"])?, j(&["RightLeg", "right_knee"])?],
            ankle: [j(&["LeftFoot", "left_ankle"])?, j(&["RightFoot", "right_ankle"])?],
        })
    }
}

/// Position of `p` along the polyline `a → b → c`, by arc length: 0 at `a`, 1 at `c` (clamped to the
/// closest point, so the result stays in 0..1 for points beside the limb).
pub fn along(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> f32 {
    let (l1, l2) = (a.distance(b), b.distance(c));
    let seg = |s: Vec3, e: Vec3| -> (f32, f32) {
        let d = e - s;
        let t = ((p - s).dot(d) / d.length_squared().max(1e-12)).clamp(0.0, 1.0);
        (t, p.distance(s + d * t))
    };
    let (t1, d1) = seg(a, b);
    let (t2, d2) = seg(b, c);
    let s = if d1 <= d2 { t1 * l1 } else { l1 + t2 * l2 };
    s / (l1 + l2).max(1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bone_names_map_to_parts() {
        for (n, p) in [
            ("Hips", Part::Torso),
            ("LowerBack", Part::Torso),
            ("LHipJoint", Part::Torso),
            ("LeftShoulder", Part::Torso),
            ("LeftArm", Part::ArmL),
            ("RightForeArm", Part::ArmR),
            ("LeftHandFinger1", Part::HandL),
            ("RThumb", Part::HandR),
            ("LeftUpLeg", Part::LegL),
            ("RightLeg", Part::LegR),
            ("LeftToeBase", Part::FootL),
            ("Neck1", Part::Head),
            ("left_elbow", Part::ArmL),
            ("right_knee", Part::LegR),
            ("left_hip", Part::LegL),
            ("spine3", Part::Torso),
        ] {
            assert_eq!(part_of_bone(n), p, "{n}");
        }
    }

    #[test]
    fn along_a_polyline() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0));
        assert!((along(Vec3::new(0.5, 0.1, 0.0), a, b, c) - 0.25).abs() < 1e-6);
        assert!((along(Vec3::new(1.1, 0.5, 0.0), a, b, c) - 0.75).abs() < 1e-6);
        assert_eq!(along(Vec3::new(-3.0, 0.0, 0.0), a, b, c), 0.0);
    }
}
