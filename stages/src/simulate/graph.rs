//! One sequence's simulation graph: pose source, the stateful simulate stage, the sinks.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use drape_body::retarget::Retargeter;
use drape_body::{BodyModel, BodyPose};
use drape_formats::cache::{CacheMeta, MeshDesc, create_writer};
use drape_formats::motion::Motion;
use drape_pipeline::{FrameMeta, Graph, SinkSpec, Spec, StageError, source_fn, transform_fn};
use drape_sim::{Fabric, GarmentSim, SequenceConfig, SequenceQuality, SimFrame};

use super::sinks::*;
use super::{LoadedGarment, SimulateError, body_cache_path};
use crate::sinks::cache::provenance;

/// One sequence to simulate.
pub struct SimulateJob {
    pub model: Arc<BodyModel>,
    pub garment: Arc<LoadedGarment>,
    pub motion: Arc<Motion>,
    /// Motion frames to output (end exclusive).
    pub frames: Range<usize>,
    pub fabric: Fabric,
    pub config: SequenceConfig,
    /// The garment cache: .usdc, .usda, .usd, .glb, .pc2 or .obj (a folder of frames).
    pub out: PathBuf,
    /// Also write the posed body: in the same cache (USD, GLB) or beside a .pc2 as `STEM.body.pc2`.
    pub with_body: bool,
    /// Solver threads (the frames do not depend on it): all cores for one sequence, 1 where a data set
    /// already runs one sequence per core.
    pub threads: usize,
    /// A PNG contact sheet of this many frames spread evenly over the run (garment over body, front and
    /// side rows), written once the last frame is simulated.
    pub preview: Option<(PathBuf, usize)>,
}

/// What a finished run measured and wrote.
#[derive(Clone, Debug, Default)]
pub struct SimulateSummary {
    pub quality: SequenceQuality,
    pub files: Vec<PathBuf>,
}

/// Build the graph of one sequence. The returned closure reads the summary once the graph has run.
pub fn simulate_graph(job: SimulateJob) -> Result<(Graph, impl FnOnce() -> SimulateSummary + use<>), SimulateError> {
    let SimulateJob {
        model,
        garment,
        motion,
        frames,
        fabric,
        config,
        out,
        with_body,
        threads,
        preview,
    } = job;
    if let Some((path, _)) = &preview
        && crate::output::OutputKind::of(path) != Some(crate::output::OutputKind::Png)
    {
        return Err(SimulateError::Output {
            path: path.clone(),
            message: "a preview is a .png contact sheet".into(),
        });
    }
    let g = &garment.garment;
    let kind = crate::output::Output::among(out.clone(), &crate::output::OutputKind::caches())
        .map_err(|e| SimulateError::Output {
            path: out.clone(),
            message: e.reason(),
        })?
        .kind();
    let mut sim = GarmentSim::new(model.clone(), &garment.topology, g, &[], &fabric, motion.fps, config)?;
    sim.set_threads(threads)?;
    let retarget = Retargeter::new(&model, &[], &motion)?;
    let facing = retarget.pose(&motion, frames.start).rotations[0];
    let provenance = provenance(
        &motion.source,
        [
            ("garment", g.name.clone()),
            ("draped_with", format!("simulation ({})", fabric.name)),
        ],
    );
    let velocity_fps = drape_formats::motion::standard_rate(motion.fps as f64);
    let meta = |meshes: Vec<MeshDesc>, path: &Path| CacheMeta {
        root_name: "Drape".into(),
        provenance: provenance.clone(),
        fps: velocity_fps,
        start_frame: frames.start as i64,
        meshes: meshes
            .into_iter()
            .map(|m| MeshDesc {
                has_velocities: stores_velocities(path),
                ..m
            })
            .collect(),
    };
    let garment_mesh = mesh_desc("garment", g.num_vertices(), &g.faces, garment.uv.as_ref());
    let body_mesh = mesh_desc("body", model.num_vertices(), &model.faces, garment.body_uv.as_ref());
    let files = Arc::new(Mutex::new(Vec::new()));
    let mut sinks = vec![];
    if with_body && kind != crate::output::OutputKind::Pc2 {
        let w = create_writer(&out, &meta(vec![garment_mesh, body_mesh], &out), None)?;
        sinks.push((out.clone(), w, Parts::Both));
    } else {
        let w = create_writer(&out, &meta(vec![garment_mesh], &out), None)?;
        sinks.push((out.clone(), w, Parts::Garment));
        if with_body {
            let p = body_cache_path(&out);
            match create_writer(&p, &meta(vec![body_mesh], &p), None) {
                Ok(w) => sinks.push((p, w, Parts::Body)),
                Err(e) => {
                    sinks.into_iter().for_each(|(_, w, _)| w.abort());
                    return Err(e.into());
                }
            }
        }
    }

    let total = frames.len() as u64;
    let (source_motion, mut next, end, fps) = (
        motion.clone(),
        frames.start,
        frames.end,
        drape_formats::motion::standard_rate(motion.fps as f64),
    );
    let source = source_fn(Some(total), move || {
        if next >= end {
            return Ok(None);
        }
        let k = (next - frames.start) as u32;
        let meta = FrameMeta::new(0, k, k as f64 / fps).with_last(next + 1 == end);
        let pose: BodyPose = retarget.pose(&source_motion, next);
        next += 1;
        Ok(Some((meta, pose)))
    });
    let mut sim = Some(sim);
    let quality = Arc::new(Mutex::new(SequenceQuality::default()));
    let q = quality.clone();
    let quality_sink = drape_pipeline::sink_fn(move |_: &FrameMeta, f: &SimFrame| {
        q.lock()
            .map_err(|_| StageError::new("quality lock"))?
            .add(&f.quality, f.stats.substeps);
        Ok(())
    });
    let builder = Graph::source("pose", source).transform(Spec::new("simulate").capacity(2), move |_| {
        // One worker: the cloth's state passes from frame to frame.
        let mut sim = sim.take();
        transform_fn(move |meta: &FrameMeta, pose: BodyPose| {
            let s = sim
                .as_mut()
                .ok_or_else(|| StageError::new("the simulator runs one worker"))?;
            let f = s.advance(&pose).map_err(StageError::new)?;
            if f.garment.iter().any(|p| !p.is_finite()) {
                return Err(StageError::new(format!("{meta}: the garment is not finite")));
            }
            Ok(f)
        })
    });
    let mut set = builder.sink(SinkSpec::new("quality"), quality_sink);
    for (path, writer, parts) in sinks {
        let name = if parts == Parts::Body { "body cache" } else { "cache" };
        set = set.sink(
            SinkSpec::new(name),
            CacheSink {
                velocity_fps: stores_velocities(&path).then_some(velocity_fps),
                path,
                writer: Some(writer),
                parts,
                files: files.clone(),
                before: None,
                held: None,
            },
        );
    }
    if let Some((path, count)) = preview {
        set = set.sink(
            SinkSpec::new("preview"),
            PreviewSheet {
                path,
                count,
                total: frames.len(),
                facing,
                model: model.clone(),
                garment: garment.clone(),
                picked: Vec::new(),
                files: files.clone(),
            },
        );
    }
    let graph = set.build()?;
    let summary = move || SimulateSummary {
        quality: quality.lock().map(|q| *q).unwrap_or_default(),
        files: files.lock().map(|f| f.clone()).unwrap_or_default(),
    };
    Ok((graph, summary))
}
