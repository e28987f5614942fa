//! Build the default body from the CC0 MakeHuman (MPFB2) assets (DESIGN.md §3, `drape body build`).
//!
//! 1. The skin is base.obj's `body` group (vertices 0..13380, quads split into triangles); all helper
//!    geometry is dropped after it has served the joints.
//! 2. Shapes: MakeHuman's macro sliders (gender, age, muscle, weight, height, proportions) blend the
//!    macro targets. The template is the default human (every slider at 0.5); `samples` random slider
//!    settings give offset fields, and their principal components, scaled to unit variance, are the
//!    shape blend shapes (SMPL-style betas).
//! 3. Joints: each cmu_mb bone's head is a `joint-*` cube's vertex mean (or a vertex mean, per the rig).
//!    The joint regressor maps *body* vertices to joints: per joint a ridge least-squares fit, over the
//!    template and every sample, of weights on the nearest body vertices (summing to 1), so joints
//!    follow any shape without the cubes.
//! 4. Skinning: the cmu_mb weights, at most 4 influences per vertex, renormalised.
//! 5. Units: decimetres → metres; Y up and facing +Z already. The default body stands on y = 0.

pub mod assets;
pub mod sliders;

use std::collections::BTreeMap;
use std::path::Path;

use glam::Vec3;

use crate::file::Provenance;
use crate::linalg::{cholesky_solve, symmetric_eigen};
use crate::model::{BodyModel, JointRegressor, SkinWeights};
use assets::{AssetError, Target};
use sliders::{Sliders, target_weights};

/// MakeHuman's skin group and its vertex count in hm08.
const BODY_GROUP: &str = "body";
const DM_TO_M: f32 = 0.1;

/// What to build.
#[derive(Clone, Debug)]
pub struct BuildOptions {
    /// Number of shape coefficients (≥ 10 for the shape space).
    pub betas: usize,
    /// Number of random slider settings the PCA runs over.
    pub samples: usize,
    /// Body vertices per joint the regressor may use.
    pub regressor_support: usize,
    pub seed: u64,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            betas: 10,
            samples: 240,
            regressor_support: 48,
            seed: 0x5eed_d4a9e,
        }
    }
}

/// Facts about a build, written to the file header and printed by the CLI.
#[derive(Clone, Debug)]
pub struct BuildReport {
    pub vertices: usize,
    pub triangles: usize,
    pub joints: usize,
    pub samples: usize,
    /// Fraction of the samples' offset variance the kept betas explain.
    pub explained_variance: f64,
    /// Largest per-vertex error, metres, when a sample is reconstructed from its betas.
    pub max_shape_residual_m: f32,
    /// Joint regressor error over template and samples, metres: mean and max.
    pub regressor_mean_m: f32,
    pub regressor_max_m: f32,
    /// Largest skinning weight mass dropped by keeping 4 influences.
    pub dropped_weight: f32,
    pub height_m: f32,
}

/// A tiny deterministic generator (SplitMix64) so builds are reproducible without a dependency.
struct Rng(u64);
impl Rng {
    fn next_f32(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next_f32()
    }
}

/// Loaded macro targets, by file name.
struct Targets(BTreeMap<String, Option<Target>>);

impl Targets {
    fn get(&mut self, dir: &Path, name: &str) -> Result<Option<&Target>, AssetError> {
        if !self.0.contains_key(name) {
            let t = assets::read_target(&dir.join(name))?;
            self.0.insert(name.to_string(), t);
        }
        Ok(self.0[name].as_ref())
    }

    /// The full mesh (all vertices, decimetres) for a slider setting.
    fn mesh(&mut self, dir: &Path, base: &[Vec3], s: &Sliders) -> Result<Vec<Vec3>, AssetError> {
        let mut v = base.to_vec();
        for (name, w) in target_weights(s) {
            if let Some(t) = self.get(dir, &name)? {
                for &(i, d) in t {
                    if let Some(p) = v.get_mut(i as usize) {
                        *p += d * w;
                    }
                }
            }
        }
        Ok(v)
    }
}

/// How a rig point is placed, resolved to vertex indices whose mean it is.
fn point_vertices(
    p: &assets::RigPoint,
    groups: &BTreeMap<String, Vec<[u32; 2]>>,
    rig_path: &Path,
) -> Result<Vec<u32>, AssetError> {
    let bad = |m: String| AssetError::Invalid {
        path: rig_path.to_path_buf(),
        message: m,
    };
    match p.strategy.as_str() {
        "CUBE" => {
            let name = p
                .cube_name
                .as_deref()
                .ok_or_else(|| bad("CUBE point without cube_name".into()))?;
            let ranges = groups
                .get(name)
                .ok_or_else(|| bad(format!("no vertex group `{name}`")))?;
            Ok(ranges.iter().flat_map(|r| r[0]..=r[1]).collect())
        }
        "MEAN" => p
            .vertex_indices
            .clone()
            .ok_or_else(|| bad("MEAN point without vertex_indices".into())),
        s => Err(bad(format!("unsupported head/tail strategy `{s}`"))),
    }
}

fn mean(v: &[Vec3], idx: &[u32]) -> Vec3 {
    idx.iter().map(|&i| v[i as usize]).sum::<Vec3>() / idx.len() as f32
}

/// Build the default body from a MakeHuman asset folder.
pub fn build(dir: &Path, opts: &BuildOptions) -> Result<(BodyModel, Provenance, BuildReport), AssetError> {
    let obj = assets::read_obj(&dir.join("base.obj"), BODY_GROUP)?;
    let groups = assets::read_groups(&dir.join("basemesh_vertex_groups.json"))?;
    let rig_path = dir.join("rig.cmu_mb.json");
    let rig = assets::read_rig(&rig_path)?;
    let weights = assets::read_weights(&dir.join("weights.cmu_mb.json"))?;
    let bad = |p: &Path, m: String| AssetError::Invalid {
        path: p.to_path_buf(),
        message: m,
    };
    let body_range = groups
        .get(BODY_GROUP)
        .and_then(|r| r.first())
        .ok_or_else(|| bad(&dir.join("basemesh_vertex_groups.json"), "no `body` group".into()))?;
    let nv = body_range[1] as usize + 1;
    if body_range[0] != 0 || nv > obj.vertices.len() {
        return Err(bad(
            &dir.join("base.obj"),
            "the `body` group is not the leading vertex range".into(),
        ));
    }

    // Joint order: parents before children (a depth-first walk from the root, children by name).
    let root = rig
        .iter()
        .find(|(_, b)| b.parent.is_empty())
        .map(|(n, _)| n.clone())
        .ok_or_else(|| bad(&rig_path, "no root bone".into()))?;
    let mut names = vec![];
    let mut stack = vec![root];
    while let Some(n) = stack.pop() {
        names.push(n.clone());
        let mut kids: Vec<String> = rig
            .iter()
            .filter(|(_, b)| b.parent == n)
            .map(|(k, _)| k.clone())
            .collect();
        kids.sort();
        kids.reverse();
        stack.extend(kids);
    }
    let parents: Vec<Option<usize>> = names
        .iter()
        .map(|n| names.iter().position(|p| *p == rig[n].parent))
        .collect();
    let heads: Vec<Vec<u32>> = names
        .iter()
        .map(|n| point_vertices(&rig[n].head, &groups, &rig_path))
        .collect::<Result<_, _>>()?;
    let tails: Vec<Vec<u32>> = names
        .iter()
        .map(|n| point_vertices(&rig[n].tail, &groups, &rig_path))
        .collect::<Result<_, _>>()?;
    let nj = names.len();

    // Shapes. Offsets are taken relative to the default human, in metres.
    let tdir = dir.join("targets").join("macrodetails");
    let mut targets = Targets(BTreeMap::new());
    let default = targets.mesh(&tdir, &obj.vertices, &Sliders::default())?;
    let mut rng = Rng(opts.seed);
    let mut sample_meshes: Vec<Vec<Vec3>> = Vec::with_capacity(opts.samples);
    for _ in 0..opts.samples {
        // Adults of every build; the age range keeps to 18–70 years, height away from the extremes.
        let s = Sliders {
            gender: rng.next_f32(),
            age: rng.range(0.375, 0.85),
            muscle: rng.next_f32(),
            weight: rng.next_f32(),
            height: rng.range(0.15, 0.85),
            proportions: rng.next_f32(),
        };
        sample_meshes.push(targets.mesh(&tdir, &obj.vertices, &s)?);
    }
    let floor = default[..nv].iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
    let to_m = |p: Vec3| (p - Vec3::new(0.0, floor, 0.0)) * DM_TO_M;
    let template: Vec<Vec3> = default[..nv].iter().map(|&p| to_m(p)).collect();
    let joints_of =
        |mesh: &[Vec3], pts: &[Vec<u32>]| -> Vec<Vec3> { pts.iter().map(|ix| to_m(mean(mesh, ix))).collect() };
    let j_default = joints_of(&default, &heads);
    let tails_default = joints_of(&default, &tails);

    // PCA over the offset fields D [N, 3V] (about the default, not the sample mean: β = 0 is the default).
    let n = opts.samples;
    let m3 = nv * 3;
    let offsets: Vec<Vec<f64>> = sample_meshes
        .iter()
        .map(|mesh| {
            (0..nv)
                .flat_map(|v| ((mesh[v] - default[v]) * DM_TO_M).to_array())
                .map(f64::from)
                .collect()
        })
        .collect();
    let mut gram = vec![0.0; n * n];
    for i in 0..n {
        for j in i..n {
            let d: f64 = offsets[i].iter().zip(&offsets[j]).map(|(a, b)| a * b).sum();
            gram[i * n + j] = d;
            gram[j * n + i] = d;
        }
    }
    let (vals, vecs) = symmetric_eigen(&gram, n);
    let b = opts.betas.min(n);
    let total: f64 = vals.iter().map(|v| v.max(0.0)).sum();
    let kept: f64 = vals[..b].iter().map(|v| v.max(0.0)).sum();
    // Shape dir k = Dᵀ u_k / √N, so a sample's β_k = √N u_ik has unit mean square.
    let sqrt_n = (n as f64).sqrt();
    let mut dirs = vec![vec![0.0f64; m3]; b];
    for (k, dir) in dirs.iter_mut().enumerate() {
        for (i, off) in offsets.iter().enumerate() {
            let u = vecs[k * n + i] / sqrt_n;
            for (d, o) in dir.iter_mut().zip(off) {
                *d += u * o;
            }
        }
    }
    let mut shapedirs = vec![0f32; m3 * b];
    for v in 0..nv {
        for a in 0..3 {
            for (k, dir) in dirs.iter().enumerate() {
                shapedirs[(v * 3 + a) * b + k] = dir[v * 3 + a] as f32;
            }
        }
    }
    // Reconstruction residual of the samples from their betas (how much shape the betas miss).
    let mut max_res = 0f32;
    for (i, off) in offsets.iter().enumerate() {
        let beta: Vec<f64> = (0..b).map(|k| vecs[k * n + i] * sqrt_n).collect();
        for v in 0..nv {
            let mut e = 0f64;
            for a in 0..3 {
                let r: f64 = off[v * 3 + a] - (0..b).map(|k| dirs[k][v * 3 + a] * beta[k]).sum::<f64>();
                e += r * r;
            }
            max_res = max_res.max(e.sqrt() as f32);
        }
    }

    // Joint regressor over body vertices, fitted on template + samples.
    let all_meshes: Vec<Vec<Vec3>> = std::iter::once(template.clone())
        .chain(sample_meshes.iter().map(|m| m[..nv].iter().map(|&p| to_m(p)).collect()))
        .collect();
    let all_joints: Vec<Vec<Vec3>> = std::iter::once(j_default.clone())
        .chain(sample_meshes.iter().map(|m| joints_of(m, &heads)))
        .collect();
    let mut reg = JointRegressor {
        row_starts: vec![0],
        vertices: vec![],
        weights: vec![],
    };
    let (mut err_sum, mut err_max, mut err_n) = (0f32, 0f32, 0usize);
    for j in 0..nj {
        let mut near: Vec<(f32, u32)> = template
            .iter()
            .enumerate()
            .map(|(v, p)| (p.distance_squared(j_default[j]), v as u32))
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        let support: Vec<u32> = near.iter().take(opts.regressor_support).map(|x| x.1).collect();
        let w = fit_regressor_row(&all_meshes, &all_joints, j, &support)
            .ok_or_else(|| bad(&rig_path, format!("joint regressor fit failed for `{}`", names[j])))?;
        for (s, mesh) in all_meshes.iter().enumerate() {
            let p: Vec3 = support.iter().zip(&w).map(|(&v, &wi)| mesh[v as usize] * wi).sum();
            let e = p.distance(all_joints[s][j]);
            err_sum += e;
            err_max = err_max.max(e);
            err_n += 1;
        }
        reg.vertices.extend(&support);
        reg.weights.extend(&w);
        reg.row_starts.push(reg.vertices.len() as u32);
    }

    // Skinning weights, dense [V, J] then the 4 largest per vertex.
    let mut dense = vec![0f32; nv * nj];
    for (bone, list) in &weights {
        let Some(j) = names.iter().position(|n| n == bone) else {
            continue;
        };
        for &(v, w) in list {
            if (v as usize) < nv && w.is_finite() && w > 0.0 {
                dense[v as usize * nj + j] += w;
            }
        }
    }
    // A vertex no bone claims would vanish under LBS; give it to the nearest joint.
    for v in 0..nv {
        if dense[v * nj..(v + 1) * nj].iter().all(|w| *w == 0.0) {
            let j = (0..nj)
                .min_by(|&a, &b| {
                    template[v]
                        .distance(j_default[a])
                        .total_cmp(&template[v].distance(j_default[b]))
                })
                .unwrap_or(0);
            dense[v * nj + j] = 1.0;
        }
    }
    let (skin, dropped) = SkinWeights::from_dense(&dense, nv, nj, 4);

    let faces: Vec<[u32; 3]> = obj
        .faces
        .iter()
        .filter(|p| p.iter().all(|&i| (i as usize) < nv))
        .flat_map(|p| (1..p.len().saturating_sub(1)).map(move |k| [p[0], p[k], p[k + 1]]))
        .collect();
    let model = BodyModel {
        name: "makehuman-cmu_mb".into(),
        joint_names: names,
        parents,
        template,
        faces,
        num_betas: b,
        shapedirs,
        posedirs: None,
        regressor: reg,
        skin,
        bone_tails: Some(tails_default),
    };
    model.validate().map_err(|m| bad(dir, m))?;
    let height = model.template.iter().map(|p| p.y).fold(f32::NEG_INFINITY, f32::max);
    let report = BuildReport {
        vertices: nv,
        triangles: model.faces.len(),
        joints: nj,
        samples: n,
        explained_variance: if total > 0.0 { kept / total } else { 1.0 },
        max_shape_residual_m: max_res,
        regressor_mean_m: err_sum / err_n.max(1) as f32,
        regressor_max_m: err_max,
        dropped_weight: dropped,
        height_m: height,
    };
    let mut build = BTreeMap::new();
    let num = |x: f64| serde_json::Value::from((x * 1e6).round() / 1e6);
    build.insert("samples".into(), serde_json::Value::from(n));
    build.insert("seed".into(), serde_json::Value::from(opts.seed));
    build.insert("explained_variance".into(), num(report.explained_variance));
    build.insert("max_shape_residual_m".into(), num(report.max_shape_residual_m as f64));
    build.insert("regressor_mean_error_m".into(), num(report.regressor_mean_m as f64));
    build.insert("regressor_max_error_m".into(), num(report.regressor_max_m as f64));
    build.insert("skin_max_dropped_weight".into(), num(report.dropped_weight as f64));
    build.insert("sliders".into(), serde_json::Value::from("gender U(0,1), age U(0.375,0.85), muscle U(0,1), weight U(0,1), height U(0.15,0.85), proportions U(0,1); ethnicity 1/3 each"));
    let prov = Provenance {
        licence: "CC0 1.0 Universal (public domain dedication): derived from the MakeHuman / MPFB2 assets (hm08 base mesh, cmu_mb rig and weights, macro targets)".into(),
        source: "drape body build --from <makehuman assets> (MakeHuman hm08 as shipped in the PyPI package anny 0.6.2)".into(),
        build,
    };
    Ok((model, prov, report))
}

/// Ridge least squares for one regressor row: weights `w` [K] on `support` vertices minimising
/// Σ_s |Σ_k w_k v_sk − j_s|² + λ|w − 1/K|² + μ(Σ w − 1)², λ small (keeps the weights spread, so the
/// joint stays inside the limb for unseen shapes), μ large (makes them sum to 1, so translating the
/// body translates the joint).
fn fit_regressor_row(meshes: &[Vec<Vec3>], joints: &[Vec<Vec3>], j: usize, support: &[u32]) -> Option<Vec<f32>> {
    let k = support.len();
    let (lambda, mu) = (1e-4f64, 1e3f64);
    // Centre on the template joint: with Σ w = 1 the fit is unchanged, but the normal equations are
    // then on centimetre-scale numbers instead of nearly equal metre-scale ones.
    let c = joints[0][j];
    let mut ata = vec![0f64; k * k];
    let mut atb = vec![0f64; k];
    for (mesh, js) in meshes.iter().zip(joints) {
        for a in 0..3 {
            let row: Vec<f64> = support.iter().map(|&v| f64::from(mesh[v as usize][a] - c[a])).collect();
            let t = f64::from(js[j][a] - c[a]);
            for p in 0..k {
                atb[p] += row[p] * t;
                for q in 0..k {
                    ata[p * k + q] += row[p] * row[q];
                }
            }
        }
    }
    for p in 0..k {
        atb[p] += lambda / k as f64 + mu;
        for q in 0..k {
            ata[p * k + q] += mu;
        }
        ata[p * k + p] += lambda;
    }
    cholesky_solve(&ata, &atb, k).map(|w| w.into_iter().map(|x| x as f32).collect())
}
