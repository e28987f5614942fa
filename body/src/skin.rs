//! Forward kinematics and linear blend skinning (glam, f32).

use glam::{Affine3A, Mat3, Mat3A, Quat, Vec3, Vec3A};

use crate::model::BodyModel;

/// A body pose: SMPL's θ as unit quaternions plus SMPL's `trans`.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyPose {
    /// [J] local joint rotations in the parent's world-aligned rest frame; joint 0 is the global
    /// orientation (about the root joint).
    pub rotations: Vec<Quat>,
    /// Added to every vertex after skinning, metres (the root joint ends at `J_0 + trans`).
    pub trans: Vec3,
}

impl BodyPose {
    /// The rest pose of a `joints`-joint body.
    pub fn rest(joints: usize) -> BodyPose {
        BodyPose {
            rotations: vec![Quat::IDENTITY; joints],
            trans: Vec3::ZERO,
        }
    }
}

/// A posed body.
#[derive(Clone, Debug)]
pub struct PosedBody {
    /// [V] world vertices, metres.
    pub vertices: Vec<Vec3>,
    /// [J] world joint positions, metres.
    pub joints: Vec<Vec3>,
    /// [J] world rotation of each joint's frame.
    pub joint_rotations: Vec<Quat>,
}

/// Forward kinematics: world (rotation, position) of every joint from rest joints [J] and a pose.
pub fn forward_kinematics(parents: &[Option<usize>], rest_joints: &[Vec3], pose: &BodyPose) -> Vec<(Quat, Vec3)> {
    let mut g: Vec<(Quat, Vec3)> = Vec::with_capacity(rest_joints.len());
    for j in 0..rest_joints.len() {
        let r = pose.rotations[j];
        let w = match parents[j] {
            None => (r, rest_joints[j] + pose.trans),
            Some(p) => {
                let (pr, pt) = g[p];
                (pr * r, pt + pr * (rest_joints[j] - rest_joints[p]))
            }
        };
        g.push(w);
    }
    g
}

/// SMPL's pose feature: (R_j − I) flattened row-major for joints 1.., [9 (J − 1)].
pub fn pose_feature(rotations: &[Quat]) -> Vec<f32> {
    let mut f = Vec::with_capacity(9 * rotations.len().saturating_sub(1));
    for q in &rotations[1..] {
        let m = Mat3::from_quat(*q) - Mat3::IDENTITY;
        for r in 0..3 {
            for c in 0..3 {
                f.push(m.col(c)[r]);
            }
        }
    }
    f
}

/// Linear blend skinning of `verts` [V] (already shaped and pose-corrected) given each joint's rest
/// position and posed world transform.
pub fn blend(model: &BodyModel, verts: &[Vec3], rest_joints: &[Vec3], world: &[(Quat, Vec3)]) -> Vec<Vec3> {
    // A_j maps a rest-space point to world: x ↦ R_j (x − J_j) + t_j.
    let a: Vec<Affine3A> = world
        .iter()
        .zip(rest_joints)
        .map(|(&(r, t), &j)| {
            let m = Mat3A::from_quat(r);
            Affine3A {
                matrix3: m,
                translation: Vec3A::from(t) - m * Vec3A::from(j),
            }
        })
        .collect();
    let k = model.skin.per_vertex;
    verts
        .iter()
        .enumerate()
        .map(|(v, &p)| {
            let p = Vec3A::from(p);
            let mut acc = Vec3A::ZERO;
            for s in v * k..(v + 1) * k {
                let w = model.skin.weights[s];
                if w != 0.0 {
                    acc += a[model.skin.joints[s] as usize].transform_point3a(p) * w;
                }
            }
            Vec3::from(acc)
        })
        .collect()
}

impl BodyModel {
    /// Pose the body: shape, add pose blend shapes (if any), forward kinematics, skinning.
    pub fn pose(&self, betas: &[f32], pose: &BodyPose) -> PosedBody {
        let mut verts = self.shaped(betas);
        let rest = self.regressor.apply(&verts);
        if let Some(pd) = &self.posedirs {
            let feat = pose_feature(&pose.rotations);
            let p = feat.len();
            for (v, x) in verts.iter_mut().enumerate() {
                for a in 0..3 {
                    let row = &pd[(v * 3 + a) * p..(v * 3 + a + 1) * p];
                    x[a] += row.iter().zip(&feat).map(|(d, f)| d * f).sum::<f32>();
                }
            }
        }
        let world = forward_kinematics(&self.parents, &rest, pose);
        let vertices = blend(self, &verts, &rest, &world);
        PosedBody {
            vertices,
            joints: world.iter().map(|w| w.1).collect(),
            joint_rotations: world.iter().map(|w| w.0).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{JointRegressor, SkinWeights};
    use std::f32::consts::FRAC_PI_2;

    /// A two-bone chain along +Y: joints at y = 0 and y = 1, vertices on the bones, hard-skinned, plus one
    /// vertex halfway blended 50/50 across the elbow.
    fn chain() -> BodyModel {
        let template = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.1, 0.5, 0.0),
            Vec3::new(0.1, 1.5, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
            Vec3::new(0.0, 1.0, 0.2),
        ];
        BodyModel {
            name: "chain".into(),
            joint_names: vec!["a".into(), "b".into()],
            parents: vec![None, Some(0)],
            template,
            faces: vec![],
            num_betas: 0,
            shapedirs: vec![],
            posedirs: None,
            // Joint a = vertex 0, joint b = vertex 1.
            regressor: JointRegressor {
                row_starts: vec![0, 1, 2],
                vertices: vec![0, 1],
                weights: vec![1.0, 1.0],
            },
            skin: SkinWeights {
                per_vertex: 2,
                joints: vec![0, 0, 0, 0, 0, 0, 1, 0, 1, 0, 0, 1],
                weights: vec![1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.5, 0.5],
            },
            bone_tails: None,
        }
    }

    #[test]
    fn two_bone_chain_matches_analytic_pose() {
        let m = chain();
        m.validate().unwrap();
        // Shoulder 90° about Z (+Y → −X), elbow another 90° about Z (−X → −Y), then translate.
        let pose = BodyPose {
            rotations: vec![Quat::from_rotation_z(FRAC_PI_2), Quat::from_rotation_z(FRAC_PI_2)],
            trans: Vec3::new(0.0, 0.0, 1.0),
        };
        let p = m.pose(&[], &pose);
        let t = Vec3::new(0.0, 0.0, 1.0);
        // Analytic: the elbow lands at (−1, 0); the upper-arm point (0.1, 0.5) turns to (−0.5, 0.1);
        // the forearm point 0.5 along the forearm and 0.1 to its side: elbow + R(180°)(0.1, 0.5).
        let want = [
            Vec3::new(0.0, 0.0, 0.0) + t,
            Vec3::new(-1.0, 0.0, 0.0) + t,
            Vec3::new(-0.5, 0.1, 0.0) + t,
            Vec3::new(-1.1, -0.5, 0.0) + t,
            Vec3::new(-1.0, -1.0, 0.0) + t,
        ];
        for (i, w) in want.iter().enumerate() {
            assert!(
                (p.vertices[i] - *w).length() < 1e-5,
                "vertex {i}: {:?} vs {w:?}",
                p.vertices[i]
            );
        }
        assert!((p.joints[1] - want[1]).length() < 1e-5);
        // The blended vertex (elbow + 0.2 z) is the average of its two rigid images, both (−1, 0, 0.2).
        assert!((p.vertices[5] - (Vec3::new(-1.0, 0.0, 0.2) + t)).length() < 1e-5);
        // LBS's known candy-wrapper effect: a 50/50 vertex off-axis under a 180° twist collapses to the axis.
        let twist = BodyPose {
            rotations: vec![Quat::IDENTITY, Quat::from_rotation_y(std::f32::consts::PI)],
            trans: Vec3::ZERO,
        };
        let q = m.pose(&[], &twist);
        assert!(
            (q.vertices[5] - Vec3::new(0.0, 1.0, 0.0)).length() < 1e-5,
            "{:?}",
            q.vertices[5]
        );
    }

    #[test]
    fn pose_feature_is_zero_at_rest() {
        assert!(pose_feature(&[Quat::IDENTITY; 4]).iter().all(|x| *x == 0.0));
        let f = pose_feature(&[Quat::IDENTITY, Quat::from_rotation_z(FRAC_PI_2)]);
        // Rz(90°) = [[0, −1, 0], [1, 0, 0], [0, 0, 1]]; minus I, row-major.
        let want = [-1.0, -1.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, 0.0];
        for (a, b) in f.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{f:?}");
        }
    }
}
