//! Canonical space (the paper's first step): remove the global orientation and translation so the
//! body's root sits at its rest place, facing +Z; restore them after draping.
//!
//! Skinning is linear in the root transform: with root rotation R₀ and SMPL `trans` t, every skinned
//! point is `R₀ (p′ − J₀) + J₀ + t`, where p′ is the same point skinned with R₀ = I, t = 0. So removal
//! and restoration are exact rigid maps about the rest root joint J₀.

use glam::{Quat, Vec3};

use crate::skin::BodyPose;

/// The global transform taken out of a pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GlobalTransform {
    pub rotation: Quat,
    pub trans: Vec3,
    /// Rest root joint J₀ the rotation turns about.
    pub root: Vec3,
}

impl GlobalTransform {
    /// Canonical → world.
    pub fn restore(&self, p: Vec3) -> Vec3 {
        self.rotation * (p - self.root) + self.root + self.trans
    }

    /// World → canonical.
    pub fn remove(&self, p: Vec3) -> Vec3 {
        self.rotation.inverse() * (p - self.root - self.trans) + self.root
    }
}

/// Split a pose into its canonical pose (identity root rotation, zero translation) and the global
/// transform; `rest_root` is the shaped body's rest root joint.
pub fn to_canonical(pose: &BodyPose, rest_root: Vec3) -> (BodyPose, GlobalTransform) {
    let mut c = pose.clone();
    c.rotations[0] = Quat::IDENTITY;
    c.trans = Vec3::ZERO;
    (
        c,
        GlobalTransform {
            rotation: pose.rotations[0],
            trans: pose.trans,
            root: rest_root,
        },
    )
}
