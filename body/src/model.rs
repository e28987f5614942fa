//! The SMPL-style body model: `M(β, θ) = W(T + B_S(β) + B_P(θ), J(β), θ, 𝒲)`.

use glam::Vec3;

/// Sparse joint regressor: joint `j` = Σ `weights[k]` · vertex `vertices[k]` over row `j`
/// (CSR: `row_starts` [J + 1] into `vertices`/`weights` [nnz]).
#[derive(Clone, Debug, PartialEq)]
pub struct JointRegressor {
    pub row_starts: Vec<u32>,
    pub vertices: Vec<u32>,
    pub weights: Vec<f32>,
}

impl JointRegressor {
    pub fn joints(&self) -> usize {
        self.row_starts.len().saturating_sub(1)
    }

    /// [J] joint positions from [V] vertices.
    pub fn apply(&self, verts: &[Vec3]) -> Vec<Vec3> {
        (0..self.joints())
            .map(|j| {
                let (a, b) = (self.row_starts[j] as usize, self.row_starts[j + 1] as usize);
                (a..b).fold(Vec3::ZERO, |acc, k| {
                    acc + verts[self.vertices[k] as usize] * self.weights[k]
                })
            })
            .collect()
    }

    /// Build from a dense [J, V] matrix, dropping exact zeros (SMPL's regressor is mostly zeros).
    pub fn from_dense(dense: &[f32], joints: usize, verts: usize) -> JointRegressor {
        let mut r = JointRegressor {
            row_starts: vec![0],
            vertices: vec![],
            weights: vec![],
        };
        for j in 0..joints {
            for v in 0..verts {
                let w = dense[j * verts + v];
                if w != 0.0 {
                    r.vertices.push(v as u32);
                    r.weights.push(w);
                }
            }
            r.row_starts.push(r.vertices.len() as u32);
        }
        r
    }
}

/// Per-vertex skinning influences, a fixed number `per_vertex` each (unused slots have weight 0).
#[derive(Clone, Debug, PartialEq)]
pub struct SkinWeights {
    pub per_vertex: usize,
    /// [V * K] joint indices.
    pub joints: Vec<u16>,
    /// [V * K] weights; each vertex's sum to 1.
    pub weights: Vec<f32>,
}

impl SkinWeights {
    /// Keep the `k` largest weights of each row of a dense [V, J] matrix and renormalise. Returns the
    /// weights and the largest weight mass dropped from any vertex (0 when `k` covers every influence).
    pub fn from_dense(dense: &[f32], verts: usize, joints: usize, k: usize) -> (SkinWeights, f32) {
        let mut s = SkinWeights {
            per_vertex: k,
            joints: Vec::with_capacity(verts * k),
            weights: Vec::with_capacity(verts * k),
        };
        let mut worst = 0f32;
        for v in 0..verts {
            let row = &dense[v * joints..(v + 1) * joints];
            let mut idx: Vec<usize> = (0..joints).filter(|&j| row[j] > 0.0).collect();
            idx.sort_by(|&a, &b| row[b].total_cmp(&row[a]));
            let total: f32 = idx.iter().map(|&j| row[j]).sum();
            let kept: f32 = idx.iter().take(k).map(|&j| row[j]).sum();
            if total > 0.0 {
                worst = worst.max(1.0 - kept / total);
            }
            for slot in 0..k {
                match idx.get(slot) {
                    Some(&j) if kept > 0.0 => {
                        s.joints.push(j as u16);
                        s.weights.push(row[j] / kept);
                    }
                    _ => {
                        s.joints.push(0);
                        s.weights.push(0.0);
                    }
                }
            }
        }
        (s, worst)
    }
}

/// The largest shape coefficient taken, in standard deviations (see [`BodyModel::check_betas`]).
pub const MAX_BETA: f32 = 5.0;

/// An SMPL-style body model. Rest frames of all joints are world-aligned (SMPL's convention): a pose's
/// local rotations turn bones about their joints in the parent's world-aligned frame.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyModel {
    pub name: String,
    /// [J] joint names (the default body: the CMU names of MakeHuman's cmu_mb rig).
    pub joint_names: Vec<String>,
    /// [J] parent joint, `None` for the root (joint 0); `parents[j] < j`.
    pub parents: Vec<Option<usize>>,
    /// [V] rest vertices at β = 0, metres, Y up, facing +Z.
    pub template: Vec<Vec3>,
    /// [T] triangles, counter-clockwise seen from outside.
    pub faces: Vec<[u32; 3]>,
    /// Number of shape coefficients B.
    pub num_betas: usize,
    /// [V * 3 * B] shape blend shapes, SMPL layout (vertex, axis, beta), metres per unit β.
    pub shapedirs: Vec<f32>,
    /// [V * 3 * P] pose blend shapes with P = 9 (J − 1), SMPL layout, if the model has them.
    pub posedirs: Option<Vec<f32>>,
    pub regressor: JointRegressor,
    pub skin: SkinWeights,
    /// [J] rest tip of each bone in the β = 0 template (the next joint or, for leaves, the bone's tail),
    /// metres; used by retargeting for the rest direction of leaf bones. `None` if unknown.
    pub bone_tails: Option<Vec<Vec3>>,
}

impl BodyModel {
    pub fn num_vertices(&self) -> usize {
        self.template.len()
    }

    pub fn num_joints(&self) -> usize {
        self.joint_names.len()
    }

    pub fn joint(&self, name: &str) -> Option<usize> {
        self.joint_names.iter().position(|n| n == name)
    }

    /// Checks shape coefficients before any work: no more than the body has, finite, and within
    /// ±[`MAX_BETA`] (the coefficients are principal components scaled to unit variance, for the
    /// MakeHuman body as for SMPL; past a few standard deviations the linear shape space leaves human
    /// proportions, and at ±50 the body is metres wide and the run spends minutes and gigabytes).
    pub fn check_betas(&self, betas: &[f32]) -> Result<(), String> {
        if betas.len() > self.num_betas {
            return Err(format!(
                "{} shape coefficients given; the body `{}` has {}",
                betas.len(),
                self.name,
                self.num_betas
            ));
        }
        if let Some((i, b)) = betas.iter().enumerate().find(|(_, b)| !b.is_finite()) {
            return Err(format!("coefficient {i} is {b}, not a finite number"));
        }
        if let Some((i, b)) = betas.iter().enumerate().find(|(_, b)| b.abs() > MAX_BETA) {
            return Err(format!(
                "coefficient {i} is {b}; shapes are within ±{MAX_BETA} (standard deviations of the body's shape space)"
            ));
        }
        Ok(())
    }

    /// [V] vertices shaped by `betas` (missing betas are 0, extra ones ignored).
    pub fn shaped(&self, betas: &[f32]) -> Vec<Vec3> {
        let b = self.num_betas;
        let nb = betas.len().min(b);
        if nb == 0 || betas[..nb].iter().all(|x| *x == 0.0) {
            return self.template.clone();
        }
        self.template
            .iter()
            .enumerate()
            .map(|(v, t)| {
                let base = v * 3 * b;
                let mut d = [0f32; 3];
                for (a, da) in d.iter_mut().enumerate() {
                    let row = &self.shapedirs[base + a * b..base + a * b + nb];
                    *da = row.iter().zip(betas).map(|(s, x)| s * x).sum();
                }
                *t + Vec3::from_array(d)
            })
            .collect()
    }

    /// [J] rest joint positions for `betas`.
    pub fn joints(&self, betas: &[f32]) -> Vec<Vec3> {
        self.regressor.apply(&self.shaped(betas))
    }

    /// Check the invariants [`crate::skin`] relies on, so a broken file fails at load, not mid-pose.
    pub fn validate(&self) -> Result<(), String> {
        let (v, j) = (self.num_vertices(), self.num_joints());
        if j == 0 || v == 0 {
            return Err("model has no vertices or no joints".into());
        }
        if self.parents.len() != j || self.parents[0].is_some() {
            return Err("kinematic tree: joint 0 must be the root".into());
        }
        if let Some(bad) = (1..j).find(|&i| !matches!(self.parents[i], Some(p) if p < i)) {
            return Err(format!(
                "kinematic tree: joint `{}` has a bad parent",
                self.joint_names[bad]
            ));
        }
        if self.shapedirs.len() != v * 3 * self.num_betas {
            return Err(format!(
                "shapedirs: expected {} values, found {}",
                v * 3 * self.num_betas,
                self.shapedirs.len()
            ));
        }
        if let Some(p) = &self.posedirs
            && p.len() != v * 3 * 9 * (j - 1)
        {
            return Err(format!(
                "posedirs: expected {} values, found {}",
                v * 3 * 9 * (j - 1),
                p.len()
            ));
        }
        if self.faces.iter().flatten().any(|&i| i as usize >= v) {
            return Err("faces: a vertex index is out of range".into());
        }
        let r = &self.regressor;
        if r.joints() != j
            || r.vertices.len() != r.weights.len()
            || *r.row_starts.last().unwrap_or(&0) as usize != r.vertices.len()
        {
            return Err("joint regressor: rows do not match the joints".into());
        }
        if r.row_starts.windows(2).any(|w| w[0] > w[1]) || r.vertices.iter().any(|&i| i as usize >= v) {
            return Err("joint regressor: a row or vertex index is out of range".into());
        }
        let s = &self.skin;
        if s.per_vertex == 0 || s.joints.len() != v * s.per_vertex || s.weights.len() != v * s.per_vertex {
            return Err("skinning weights: expected per-vertex influences for every vertex".into());
        }
        if s.joints.iter().any(|&i| i as usize >= j) {
            return Err("skinning weights: a joint index is out of range".into());
        }
        if self.template.iter().any(|p| !p.is_finite()) || self.shapedirs.iter().any(|x| !x.is_finite()) {
            return Err("template or shapedirs: not finite".into());
        }
        if let Some(t) = &self.bone_tails
            && t.len() != j
        {
            return Err("bone tails: one per joint expected".into());
        }
        Ok(())
    }
}
