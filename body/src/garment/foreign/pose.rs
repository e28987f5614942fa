//! The arms' pose a garment was made in, from its sleeves: T-pose (CLOTH3D, SMPL pipelines, most
//! game assets), our body's rest A-pose (upper arms 48° below horizontal, elbows bent forward), or
//! anything between.
//!
//! A sleeve ends in an opening, a boundary loop of the mesh beside the shoulder; its centroid lies on
//! the arm's axis. The upper arm is turned at the shoulder joint, about the body's forward axis (arms
//! are raised sideways), so that the rest arm's point as far from the shoulder along the arm as the
//! opening is lands on the opening as seen from the front: for a short sleeve that is the upper arm's
//! direction, for a long one the whole arm's. The elbow keeps its rest bend: a garment made with
//! straight arms drapes a little off the forearm (the simulator fits it).

use glam::{Quat, Vec3};

use crate::garment::parts::Landmarks;
use crate::model::BodyModel;
use crate::skin::BodyPose;

/// How the pose is chosen (`drape garment fit --pose`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PoseChoice {
    /// From the sleeves; the rest pose when there are none.
    Auto,
    /// Our body's rest pose (an A-pose).
    A,
    /// Upper arms horizontal.
    T,
}

impl PoseChoice {
    pub fn parse(s: &str) -> Option<PoseChoice> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Some(PoseChoice::Auto),
            "a" => Some(PoseChoice::A),
            "t" => Some(PoseChoice::T),
            _ => None,
        }
    }
}

/// Openings nearer the shoulder joint than this (metres) are armholes: they say nothing of the arm.
const MIN_SLEEVE_REACH: f32 = 0.1;

/// The arms' pose found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmPose {
    /// World rotation of each upper arm (left, right) from the rest pose, at its shoulder joint.
    pub rotations: [Quat; 2],
    /// Each sleeve's direction, degrees below horizontal (`None`: no sleeve found on that side).
    pub sleeve_deg: [Option<f32>; 2],
    /// Each upper arm's direction after the turn, degrees below horizontal.
    pub arm_deg: [f32; 2],
}

impl ArmPose {
    /// What the pose is called in the report.
    pub fn name(&self) -> &'static str {
        let turned = self
            .rotations
            .iter()
            .map(|q| q.angle_between(Quat::IDENTITY).to_degrees())
            .fold(0.0f32, f32::max);
        if turned < 5.0 {
            "rest pose (A-pose)"
        } else if self.arm_deg.iter().all(|a| a.abs() < 12.0) {
            "T-pose"
        } else {
            "arms between A- and T-pose"
        }
    }

    /// The body pose: the rest pose with the upper arms turned (their parents stay at rest, so the
    /// world rotation is the joint's local one).
    pub fn body_pose(&self, model: &BodyModel) -> BodyPose {
        let mut p = BodyPose::rest(model.num_joints());
        for (s, name) in [(0, ["LeftArm", "left_shoulder"]), (1, ["RightArm", "right_shoulder"])] {
            if let Some(j) = name.iter().find_map(|n| model.joint(n)) {
                p.rotations[j] = self.rotations[s];
            }
        }
        p
    }
}

/// The boundary loops of a mesh: vertex sets of the components of its boundary edges (edges with one
/// face).
pub fn boundary_loops(num_vertices: usize, faces: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut count = std::collections::HashMap::<(u32, u32), u32>::new();
    for f in faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            *count.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let mut edges: Vec<[u32; 3]> = count
        .into_iter()
        .filter(|&(_, c)| c == 1)
        .map(|((a, b), _)| [a, b, b])
        .collect();
    edges.sort_unstable();
    let (comp, n) = crate::garment::mesh::components(num_vertices, &edges);
    let mut loops = vec![Vec::new(); n];
    for (v, &c) in comp.iter().enumerate() {
        if c != u32::MAX {
            loops[c as usize].push(v as u32);
        }
    }
    loops
}

/// The sleeve openings (left, right) of a garment placed on the rest body (`placed` [V] metres): the
/// boundary loop on each side whose centroid lies outside the shoulder and above the hips, farthest
/// from the shoulder.
pub fn sleeve_openings(placed: &[Vec3], faces: &[[u32; 3]], l: &Landmarks) -> [Option<Vec3>; 2] {
    let mut out = [None; 2];
    for lp in boundary_loops(placed.len(), faces) {
        let c = lp.iter().map(|&i| placed[i as usize]).sum::<Vec3>() / lp.len() as f32;
        for (slot, sh) in out.iter_mut().zip(l.shoulder) {
            let outside = c.x * sh.x.signum() > sh.x.abs() + 0.04;
            if outside && c.y > l.hips.y + 0.1 && c.distance(sh) >= MIN_SLEEVE_REACH {
                let far = slot.is_none_or(|o: Vec3| c.distance(sh) > o.distance(sh));
                if far {
                    *slot = Some(c);
                }
            }
        }
    }
    out
}

/// The point `dist` metres from `a` along the polyline `a → b → c` (clamped to its ends).
fn at_arc(a: Vec3, b: Vec3, c: Vec3, dist: f32) -> Vec3 {
    let l1 = a.distance(b);
    if dist <= l1 {
        a + (b - a) * (dist / l1.max(1e-9))
    } else {
        let t = ((dist - l1) / b.distance(c).max(1e-9)).min(1.0);
        b + (c - b) * t
    }
}

/// The turn about the body's forward axis (Z) that takes `from` to `to` seen from the front. Arms go
/// from an A- to a T-pose by raising them sideways; the smallest rotation between the two directions
/// would also twist the arm about itself where the elbow is bent (the rest forearm points forward), and
/// a long sleeve then unposes onto a forearm where the garment's is not.
fn frontal_turn(from: Vec3, to: Vec3) -> Quat {
    let (a, b) = (from.truncate(), to.truncate());
    Quat::from_rotation_z(a.perp_dot(b).atan2(a.dot(b)))
}

fn below_horizontal(d: Vec3) -> f32 {
    (-d.normalize_or_zero().y).clamp(-1.0, 1.0).asin().to_degrees()
}

/// The rest pose with both upper arms raised a share `t` of the way to horizontal (0: rest, 1: T-pose),
/// the candidates the placement tries before the sleeves are found.
pub fn raised(l: &Landmarks, t: f32) -> ArmPose {
    let full = arm_pose(l, PoseChoice::T, [None; 2]);
    let rotations = full.rotations.map(|q| Quat::IDENTITY.slerp(q, t));
    let arm_deg = [0, 1].map(|s| below_horizontal(rotations[s] * (l.elbow[s] - l.shoulder[s])));
    ArmPose {
        rotations,
        sleeve_deg: [None; 2],
        arm_deg,
    }
}

/// The arms' pose for `choice`, from the sleeve `openings` when it is [`PoseChoice::Auto`].
pub fn arm_pose(l: &Landmarks, choice: PoseChoice, openings: [Option<Vec3>; 2]) -> ArmPose {
    let mut rotations = [Quat::IDENTITY; 2];
    let mut sleeve_deg = [None; 2];
    for s in 0..2 {
        let (sh, el, wr) = (l.shoulder[s], l.elbow[s], l.wrist[s]);
        let rest = (el - sh).normalize_or_zero();
        if let Some(c) = openings[s] {
            sleeve_deg[s] = Some(below_horizontal(c - sh));
        }
        rotations[s] = match choice {
            PoseChoice::A => Quat::IDENTITY,
            PoseChoice::T => frontal_turn(rest, Vec3::new(rest.x.signum(), 0.0, 0.0)),
            PoseChoice::Auto => match openings[s] {
                Some(c) => frontal_turn(at_arc(sh, el, wr, c.distance(sh)) - sh, c - sh),
                None => Quat::IDENTITY,
            },
        };
    }
    let arm_deg = [0, 1].map(|s| below_horizontal(rotations[s] * (l.elbow[s] - l.shoulder[s])));
    ArmPose {
        rotations,
        sleeve_deg,
        arm_deg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_strip_has_one_boundary_loop_and_a_tube_two() {
        // A ring of 4 quads (a tube, open at both ends): two loops of 4 vertices.
        let n = 4u32;
        let mut f = vec![];
        for i in 0..n {
            let (a, b, c, d) = (i, (i + 1) % n, i + n, (i + 1) % n + n);
            f.push([a, b, d]);
            f.push([a, d, c]);
        }
        let mut loops = boundary_loops(8, &f);
        loops.sort();
        assert_eq!(loops, vec![vec![0, 1, 2, 3], vec![4, 5, 6, 7]]);
    }

    #[test]
    fn at_arc_walks_the_polyline() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0));
        assert_eq!(at_arc(a, b, c, 0.5), Vec3::new(0.5, 0.0, 0.0));
        assert_eq!(at_arc(a, b, c, 1.5), Vec3::new(1.0, 0.5, 0.0));
        assert_eq!(at_arc(a, b, c, 9.0), c);
    }
}
