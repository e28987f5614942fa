//! `drape eval`: drape the motions of a training set's split through the same graph `drape run` uses
//! (the model or the baseline, push-out off, PC2 out) and measure the result against the simulation
//! (DESIGN.md §3b): V2V, Chamfer, vertices inside the body, surface-area difference to the template,
//! edge-length and normal error, and frame-to-frame jitter against the simulation's; per item, per
//! garment, per motion and overall.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use drape_body::garment::mesh::{unique_edges, vertex_normals};
use drape_formats::cache::read_pc2;
use drape_pipeline::{CancelToken, RunReport};
use drape_sim::dataset::{self, DatasetIndex};
use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::drape::{self, GraphOptions};
use crate::garment::{BodyAssets, GarmentSpec};
use crate::post::inside_vertices;
use crate::pyramids::ModelSet;
use crate::sequence::{FrameRange, RunOptions, SequenceSpec};
use crate::training_set::{Split, TrainingIndex};

pub struct EvalJob {
    /// The training set whose split is measured (its source simulation is the reference).
    pub data: PathBuf,
    pub split: Split,
    /// `None`: the baseline (the template skinned with the body).
    pub model: Option<Arc<ModelSet>>,
    pub levels: Option<usize>,
    pub seed: u64,
    /// Where the drapes are written (PC2, one per item, with the body beside it).
    pub work: PathBuf,
    /// Only items whose id contains this.
    pub filter: Option<String>,
}

/// The measures of one item or an aggregate (frame-weighted means).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Measures {
    pub frames: usize,
    /// Mean vertex-to-vertex distance (mm).
    pub v2v_mm: f64,
    /// Symmetric mean nearest-point distance between the vertex sets (mm).
    pub chamfer_mm: f64,
    /// Garment vertices inside the body, before push-out (%), and the simulation's own.
    pub inside_percent: f64,
    pub sim_inside_percent: f64,
    /// |area − template area| (m²), and the simulation's.
    pub area_diff_m2: f64,
    pub sim_area_diff_m2: f64,
    /// Mean |edge length − the simulation's| (mm).
    pub edge_error_mm: f64,
    /// Mean angle between vertex normals and the simulation's (degrees).
    pub normal_error_deg: f64,
    /// Mean vertex acceleration (m/s²), and the simulation's on the same frames.
    pub jitter: f64,
    pub sim_jitter: f64,
}

impl Measures {
    fn add_weighted(&mut self, m: &Measures) {
        let (a, b) = (self.frames as f64, m.frames as f64);
        let t = (a + b).max(1.0);
        let mix = |x: f64, y: f64| (x * a + y * b) / t;
        self.v2v_mm = mix(self.v2v_mm, m.v2v_mm);
        self.chamfer_mm = mix(self.chamfer_mm, m.chamfer_mm);
        self.inside_percent = mix(self.inside_percent, m.inside_percent);
        self.sim_inside_percent = mix(self.sim_inside_percent, m.sim_inside_percent);
        self.area_diff_m2 = mix(self.area_diff_m2, m.area_diff_m2);
        self.sim_area_diff_m2 = mix(self.sim_area_diff_m2, m.sim_area_diff_m2);
        self.edge_error_mm = mix(self.edge_error_mm, m.edge_error_mm);
        self.normal_error_deg = mix(self.normal_error_deg, m.normal_error_deg);
        self.jitter = mix(self.jitter, m.jitter);
        self.sim_jitter = mix(self.sim_jitter, m.sim_jitter);
        self.frames += m.frames;
    }
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ItemResult {
    pub id: String,
    pub garment: String,
    pub motion: String,
    #[serde(flatten)]
    pub measures: Measures,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct EvalReport {
    /// `baseline` or the model folder.
    pub mode: String,
    pub split: Split,
    pub items: Vec<ItemResult>,
    pub by_garment: Vec<(String, Measures)>,
    pub by_motion: Vec<(String, Measures)>,
    pub overall: Measures,
    /// Frames per second of the whole drape graph over every item.
    pub frames_per_second: f64,
}

fn group(items: &[ItemResult], key: impl Fn(&ItemResult) -> &str) -> Vec<(String, Measures)> {
    let mut out: Vec<(String, Measures)> = Vec::new();
    for it in items {
        let k = key(it).to_string();
        match out.iter_mut().find(|(g, _)| *g == k) {
            Some((_, m)) => m.add_weighted(&it.measures),
            None => out.push((k, it.measures.clone())),
        }
    }
    out
}

fn area(v: &[Vec3], faces: &[[u32; 3]]) -> f64 {
    faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| v[i as usize]);
            0.5 * (b - a).cross(c - a).length() as f64
        })
        .sum()
}

/// Mean over `a` of the distance to the nearest point of `b`.
fn one_sided(a: &[Vec3], b: &[Vec3]) -> f64 {
    a.iter()
        .map(|p| {
            b.iter()
                .map(|q| p.distance_squared(*q))
                .fold(f32::INFINITY, f32::min)
                .sqrt() as f64
        })
        .sum::<f64>()
        / a.len().max(1) as f64
}

/// Mean vertex acceleration |p(t+1) − 2p(t) + p(t−1)| · fps² over the inner frames (m/s²).
fn jitter(frames: &[Vec<Vec3>], fps: f64) -> f64 {
    if frames.len() < 3 {
        return 0.0;
    }
    let mut s = 0.0;
    let mut n = 0usize;
    for w in frames.windows(3) {
        for ((a, b), c) in w[0].iter().zip(&w[1]).zip(&w[2]) {
            s += (*c - 2.0 * *b + *a).length() as f64;
            n += 1;
        }
    }
    s / n.max(1) as f64 * fps * fps
}

/// Measures of one drape against the simulation, frame by frame.
pub fn measure(
    pred: &[Vec<Vec3>],
    sim: &[Vec<Vec3>],
    body: &[Vec<Vec3>],
    body_faces: &[[u32; 3]],
    faces: &[[u32; 3]],
    template: &[Vec3],
    fps: f64,
) -> Measures {
    let n = pred.len().min(sim.len());
    let es = unique_edges(faces);
    let template_area = area(template, faces);
    let mut m = Measures {
        frames: n,
        ..Measures::default()
    };
    // Chamfer is quadratic in the vertex count: measured on at most 16 evenly spaced frames.
    let chamfer_every = n.div_ceil(16).max(1);
    let mut chamfer_frames = 0usize;
    for t in 0..n {
        let (p, g) = (&pred[t], &sim[t]);
        let nv = p.len().max(1) as f64;
        m.v2v_mm += p.iter().zip(g).map(|(a, b)| a.distance(*b) as f64).sum::<f64>() / nv * 1000.0;
        if t % chamfer_every == 0 {
            m.chamfer_mm += 0.5 * (one_sided(p, g) + one_sided(g, p)) * 1000.0;
            chamfer_frames += 1;
        }
        if let Some(b) = body.get(t) {
            m.inside_percent += inside_vertices(p, b, body_faces).len() as f64 / nv * 100.0;
            m.sim_inside_percent += inside_vertices(g, b, body_faces).len() as f64 / nv * 100.0;
        }
        m.area_diff_m2 += (area(p, faces) - template_area).abs();
        m.sim_area_diff_m2 += (area(g, faces) - template_area).abs();
        m.edge_error_mm += es
            .iter()
            .map(|&(a, b)| {
                let (a, b) = (a as usize, b as usize);
                (p[a].distance(p[b]) - g[a].distance(g[b])).abs() as f64
            })
            .sum::<f64>()
            / es.len().max(1) as f64
            * 1000.0;
        let (np, ng) = (vertex_normals(p, faces), vertex_normals(g, faces));
        m.normal_error_deg += np
            .iter()
            .zip(&ng)
            .map(|(a, b)| (a.dot(*b).clamp(-1.0, 1.0) as f64).acos().to_degrees())
            .sum::<f64>()
            / nv;
    }
    let k = n.max(1) as f64;
    m.v2v_mm /= k;
    m.chamfer_mm /= chamfer_frames.max(1) as f64;
    m.inside_percent /= k;
    m.sim_inside_percent /= k;
    m.area_diff_m2 /= k;
    m.sim_area_diff_m2 /= k;
    m.edge_error_mm /= k;
    m.normal_error_deg /= k;
    m.jitter = jitter(&pred[..n], fps);
    m.sim_jitter = jitter(&sim[..n], fps);
    m
}

/// Why an evaluation could not run or measure.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Data(#[from] crate::training_set::TrainingSetError),
    #[error(transparent)]
    Dataset(#[from] dataset::DatasetError),
    #[error("{}: no {split:?} items to evaluate", data.display())]
    NoItems { data: PathBuf, split: Split },
    #[error(transparent)]
    Io(#[from] crate::error::PathIo),
    /// The simulated data set's body could not be rebuilt.
    #[error(transparent)]
    Body(#[from] crate::training_set::SourceBodyError),
    #[error("{}: item {id} is not in the simulated data set", index.display())]
    MissingItem { index: PathBuf, id: String },
    #[error(transparent)]
    Graph(#[from] drape_pipeline::PipelineError),
    /// The caller's graph run failed.
    #[error(transparent)]
    Run(crate::error::BoxError),
    #[error("cancelled")]
    Cancelled,
    #[error(transparent)]
    Sequence(#[from] crate::sequence::SequenceError),
    #[error(transparent)]
    Garment(#[from] crate::garment::GarmentError),
    #[error("{}: {source}", path.display())]
    Cache {
        path: PathBuf,
        #[source]
        source: drape_formats::cache::CacheError,
    },
}

fn read_frames(path: &Path) -> Result<Vec<Vec<Vec3>>, EvalError> {
    let c = read_pc2(path).map_err(|source| EvalError::Cache {
        path: path.to_path_buf(),
        source,
    })?;
    let frames = c
        .frames
        .iter()
        .map(|f| f.iter().map(|p| Vec3::from_array(*p)).collect())
        .collect();
    Ok(frames)
}

/// Drapes every item of the split in one graph run, then measures each against the simulation.
pub fn evaluate(
    job: &EvalJob,
    cancel: &CancelToken,
    run: impl FnOnce(drape_pipeline::Graph) -> Result<RunReport, crate::error::BoxError>,
) -> Result<EvalReport, EvalError> {
    let index = TrainingIndex::read(&job.data)?;
    let src_path = index.source.join(dataset::INDEX_FILE);
    let src: DatasetIndex = dataset::read_json(&src_path)?;
    let items: Vec<_> = index
        .items
        .iter()
        .filter(|i| i.split == job.split)
        .filter(|i| job.filter.as_ref().is_none_or(|f| i.id.contains(f.as_str())))
        .collect();
    if items.is_empty() {
        return Err(EvalError::NoItems {
            data: job.data.clone(),
            split: job.split,
        });
    }
    std::fs::create_dir_all(&job.work).map_err(crate::error::PathIo::at(&job.work))?;
    let model = crate::training_set::source_body(&src)?;
    let assets = Arc::new(BodyAssets::new(model));
    let mut specs = Vec::new();
    let mut plan = Vec::new();
    for it in &items {
        let rec = src
            .items
            .iter()
            .find(|r| r.id == it.id)
            .ok_or_else(|| EvalError::MissingItem {
                index: src_path.clone(),
                id: it.id.clone(),
            })?;
        let g = &index.garments[it.garment];
        let out = job.work.join(format!("{}.pc2", it.id));
        specs.push(SequenceSpec {
            name: it.id.clone(),
            motion: PathBuf::from(&rec.key.motion),
            garment: GarmentSpec::Obj(g.template.clone()),
            frames: FrameRange {
                start: Some(rec.first_frame),
                end: Some(rec.first_frame + rec.frames),
            },
            seed: job.seed,
            outputs: vec![crate::output::Output::new(out.clone()).expect("a .pc2")],
            rate: None,
        });
        plan.push((it, rec.clone(), out));
    }
    let opts = RunOptions {
        assets: assets.clone(),
        betas: Vec::new(),
        model: job.model.clone(),
        levels: job.levels,
        with_body: true,
        clean_temporaries: true,
    };
    let graph_opts = GraphOptions {
        push_out: None,
        ..GraphOptions::default()
    };
    let built = drape::build(specs, opts, &graph_opts, None)?;
    let report = run(built.graph).map_err(EvalError::Run)?;
    if cancel.is_cancelled() {
        return Err(EvalError::Cancelled);
    }
    let first_failure = built
        .log
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .failed
        .drain(..)
        .next();
    if let Some(e) = first_failure {
        return Err(EvalError::Sequence(e));
    }
    let mut results = Vec::new();
    for (it, rec, out) in plan {
        let g = &index.garments[it.garment];
        let garment = assets.garment(&GarmentSpec::Obj(g.template.clone()))?.garment;
        // PC2's rate field is the sample step, not frames per second: the record has the motion's.
        let pred = read_frames(&out)?;
        let fps = rec.fps as f64;
        let body = read_frames(&crate::simulate::body_cache_path(&out))?;
        let sim = read_frames(&index.source.join(&rec.output))?;
        let measures = measure(
            &pred,
            &sim,
            &body,
            &assets.model.faces,
            &garment.faces,
            &garment.rest,
            fps,
        );
        results.push(ItemResult {
            id: it.id.clone(),
            garment: g.name.clone(),
            motion: it.motion.clone(),
            measures,
        });
    }
    let mut overall = Measures::default();
    for r in &results {
        overall.add_weighted(&r.measures);
    }
    Ok(EvalReport {
        mode: job
            .model
            .as_ref()
            .map_or_else(|| "baseline".into(), |m| m.dir.display().to_string()),
        split: job.split,
        by_garment: group(&results, |r| &r.garment),
        by_motion: group(&results, |r| &r.motion),
        items: results,
        overall,
        frames_per_second: report.frames_per_second(),
    })
}

/// The report as a markdown table: one row per item, garment, motion and overall.
pub fn markdown(r: &EvalReport) -> String {
    let mut s = format!(
        "Evaluation of {} on the {:?} split ({} frames, {:.1} frames/s through the drape graph)\n\n",
        r.mode, r.split, r.overall.frames, r.frames_per_second
    );
    s.push_str(
        "| rows | frames | V2V mm | Chamfer mm | inside % (sim) | area diff m² (sim) | edge err mm | normal err ° | jitter m/s² (sim) |\n",
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|\n");
    let row = |name: &str, m: &Measures| {
        format!(
            "| {name} | {} | {:.2} | {:.2} | {:.2} ({:.2}) | {:.4} ({:.4}) | {:.2} | {:.2} | {:.2} ({:.2}) |\n",
            m.frames,
            m.v2v_mm,
            m.chamfer_mm,
            m.inside_percent,
            m.sim_inside_percent,
            m.area_diff_m2,
            m.sim_area_diff_m2,
            m.edge_error_mm,
            m.normal_error_deg,
            m.jitter,
            m.sim_jitter
        )
    };
    for it in &r.items {
        s.push_str(&row(&it.id, &it.measures));
    }
    for (g, m) in &r.by_garment {
        s.push_str(&row(&format!("garment {g}"), m));
    }
    for (g, m) in &r.by_motion {
        s.push_str(&row(&format!("motion {g}"), m));
    }
    s.push_str(&row("**overall**", &r.overall));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> (Vec<Vec3>, Vec<[u32; 3]>) {
        (
            vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            vec![[0, 1, 2], [0, 2, 3]],
        )
    }

    #[test]
    fn a_rigid_shift_has_analytic_measures() {
        let (v, f) = square();
        // The "prediction" is the reference moved 3 mm along +z every frame; the reference moves
        // with constant velocity (zero acceleration).
        let sim: Vec<Vec<Vec3>> = (0..5)
            .map(|t| v.iter().map(|p| *p + Vec3::X * t as f32 * 0.01).collect())
            .collect();
        let pred: Vec<Vec<Vec3>> = sim
            .iter()
            .map(|fr| fr.iter().map(|p| *p + Vec3::Z * 0.003).collect())
            .collect();
        let m = measure(&pred, &sim, &[], &[], &f, &v, 30.0);
        assert_eq!(m.frames, 5);
        assert!((m.v2v_mm - 3.0).abs() < 1e-3, "{}", m.v2v_mm);
        // Nearest points of a shifted copy of a 1 m square's corners are the same corners.
        assert!((m.chamfer_mm - 3.0).abs() < 1e-3, "{}", m.chamfer_mm);
        assert!(m.edge_error_mm < 1e-3 && m.normal_error_deg < 1e-2 && m.area_diff_m2 < 1e-6);
        assert!(m.jitter < 1e-3 && m.sim_jitter < 1e-3, "{} {}", m.jitter, m.sim_jitter);
    }

    #[test]
    fn stretch_and_shake_show_in_edges_area_and_jitter() {
        let (v, f) = square();
        let sim: Vec<Vec<Vec3>> = (0..4).map(|_| v.clone()).collect();
        // Scaled by 1.1 (edges 10 % longer, area 21 % larger), alternating ±1 mm in z every frame.
        let pred: Vec<Vec<Vec3>> = (0..4)
            .map(|t| {
                let z = if t % 2 == 0 { 0.001 } else { -0.001 };
                v.iter().map(|p| *p * 1.1 + Vec3::Z * z).collect()
            })
            .collect();
        let m = measure(&pred, &sim, &[], &[], &f, &v, 10.0);
        // Edges: four sides of 1 m and one diagonal of √2 m, each 10 % longer.
        let want_edge = (4.0 * 100.0 + 2f64.sqrt() * 100.0) / 5.0;
        assert!((m.edge_error_mm - want_edge).abs() < 0.01, "{}", m.edge_error_mm);
        assert!((m.area_diff_m2 - 0.21).abs() < 1e-4, "{}", m.area_diff_m2);
        // |z(t+1) − 2 z(t) + z(t−1)| = 4 mm, × fps² = 100 → 0.4 m/s².
        assert!((m.jitter - 0.4).abs() < 1e-4, "{}", m.jitter);
    }
}
