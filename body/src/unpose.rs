//! Canonical space for garments (DESIGN.md §2, eq. 1 of the paper): find `G_c` with
//! `S(G_c + [β·B]^M, θ; W) = G`, and the inverse.
//!
//! Each garment vertex carries its topology vertex's skinning weights, so its posed position is
//! `G_i = M_i (G_c,i + s_i + p_i(θ))` with `M_i = Σ_j w_ij A_j` the blended affine transform of the
//! skeleton, `s_i` the shape offset and `p_i` the pose blend shape offset. Neither offset depends on `G_c`,
//! so the inverse is closed form: `G_c,i = M_i⁻¹ G_i − s_i − p_i(θ)` (no iterative refinement is needed;
//! the least-squares step of the paper only matters when pose correctives depend on the garment).
//! The global orientation and translation are removed first with [`crate::canonical`], exactly.

use glam::{Affine3A, Mat3A, Vec3, Vec3A};

use crate::canonical::{GlobalTransform, to_canonical};
use crate::garment::SkinBinding;
use crate::model::BodyModel;
use crate::skin::{BodyPose, forward_kinematics, pose_feature};

/// The per-vertex transforms of one frame for a garment's binding.
pub struct GarmentFrame {
    /// [N] blended transforms of the canonical pose (global orientation removed).
    pub blended: Vec<Affine3A>,
    /// [N] shape offsets `[β·B]^M`.
    pub shape: Vec<Vec3>,
    /// [N] pose blend shape offsets (zero when the model has none).
    pub pose: Vec<Vec3>,
    pub global: GlobalTransform,
}

impl GarmentFrame {
    pub fn new(model: &BodyModel, binding: &SkinBinding, betas: &[f32], pose: &BodyPose) -> GarmentFrame {
        let rest = model.joints(betas);
        let (canon, global) = to_canonical(pose, rest[0]);
        let world = forward_kinematics(&model.parents, &rest, &canon);
        // A_j: rest space → canonical posed space, x ↦ R_j (x − J_j) + t_j.
        let a: Vec<Affine3A> = world
            .iter()
            .zip(&rest)
            .map(|(&(r, t), &j)| {
                let m = Mat3A::from_quat(r);
                Affine3A {
                    matrix3: m,
                    translation: Vec3A::from(t) - m * Vec3A::from(j),
                }
            })
            .collect();
        let k = binding.per_vertex;
        let blended = (0..binding.len())
            .map(|v| {
                let mut m = Affine3A {
                    matrix3: Mat3A::ZERO,
                    translation: Vec3A::ZERO,
                };
                for s in v * k..(v + 1) * k {
                    let w = binding.weights[s];
                    if w != 0.0 {
                        let aj = &a[binding.joints[s] as usize];
                        m.matrix3 += aj.matrix3 * w;
                        m.translation += aj.translation * w;
                    }
                }
                m
            })
            .collect();
        let shape = binding.shape_offsets(betas);
        let pose_off = match &binding.posedirs {
            Some(pd) => {
                let feat = pose_feature(&canon.rotations);
                let p = feat.len();
                (0..binding.len())
                    .map(|v| {
                        Vec3::from_array(std::array::from_fn(|a| {
                            pd[(v * 3 + a) * p..(v * 3 + a + 1) * p]
                                .iter()
                                .zip(&feat)
                                .map(|(d, f)| d * f)
                                .sum()
                        }))
                    })
                    .collect()
            }
            None => vec![Vec3::ZERO; binding.len()],
        };
        GarmentFrame {
            blended,
            shape,
            pose: pose_off,
            global,
        }
    }

    /// Canonical (unposed, unshaped) garment `G_c` [N] → posed world garment [N]: reshape, skin, restore
    /// orientation and translation.
    pub fn skin(&self, canonical: &[Vec3]) -> Vec<Vec3> {
        canonical
            .iter()
            .enumerate()
            .map(|(i, &g)| {
                self.global.restore(Vec3::from(
                    self.blended[i].transform_point3a(Vec3A::from(g + self.shape[i] + self.pose[i])),
                ))
            })
            .collect()
    }

    /// Canonical `G_c` [N] → posed garment with the global orientation still removed (the paper's
    /// canonical posed space, where the body condition image lives).
    pub fn skin_canonical(&self, canonical: &[Vec3]) -> Vec<Vec3> {
        canonical
            .iter()
            .enumerate()
            .map(|(i, &g)| Vec3::from(self.blended[i].transform_point3a(Vec3A::from(g + self.shape[i] + self.pose[i]))))
            .collect()
    }

    /// Posed world garment [N] → canonical `G_c` [N]: remove orientation, unpose (closed-form inverse
    /// of each blended transform), unshape.
    pub fn unpose(&self, posed: &[Vec3]) -> Vec<Vec3> {
        posed
            .iter()
            .enumerate()
            .map(|(i, &g)| {
                let c = Vec3A::from(self.global.remove(g));
                // Inverse in f64-free form: glam inverts the 3×3 by its adjugate; blended transforms of
                // nearby rotations are well conditioned (LBS only collapses near 180° twists).
                let inv = self.blended[i].inverse();
                Vec3::from(inv.transform_point3a(c)) - self.shape[i] - self.pose[i]
            })
            .collect()
    }

    /// Posed world tangent planes [N] (a point `q` and unit normal `n` per vertex) → canonical
    /// planes `(b, m)` such that for any canonical `x` of vertex `i`, `(x − b)·m` is exactly the
    /// signed distance of its skinned image from the posed plane: with the posed point
    /// `G(A(x + s + p) + t)` (`G` rigid), `b` is the unposed `q` and `m = Aᵀ Rᵀ n`, not normalised
    /// (its length carries the blended transform's stretch). The body collision term uses it.
    pub fn unpose_planes(&self, points: &[Vec3], normals: &[Vec3]) -> (Vec<Vec3>, Vec<Vec3>) {
        let b = self.unpose(points);
        let m = normals
            .iter()
            .enumerate()
            .map(|(i, &n)| {
                let n = self.global.rotation.inverse() * n;
                (self.blended[i].matrix3.transpose() * Vec3A::from(n)).into()
            })
            .collect();
        (b, m)
    }

    /// Posed body-space normals [N] → canonical normals (the inverse-transpose of each blended transform,
    /// after removing the global rotation).
    pub fn unpose_normals(&self, normals: &[Vec3]) -> Vec<Vec3> {
        normals
            .iter()
            .enumerate()
            .map(|(i, &n)| {
                let n = self.global.rotation.inverse() * n;
                (self.blended[i].matrix3.transpose() * Vec3A::from(n))
                    .normalize_or_zero()
                    .into()
            })
            .collect()
    }
}
