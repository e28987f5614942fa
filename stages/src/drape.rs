//! Graph assembly: the drape graph of DESIGN.md §1 from a list of sequences.
//!
//! ```text
//! read ─▶ pose ─▶ [encode ─▶ level0 ─▶ level1 ─▶ level2 ─▶ level3] ─▶ skin ─▶ post ─▶ [cache] | [preview] | metrics
//! ```
//! The level stages run in model mode only; the cache and preview sinks are attached when an output
//! asks for them. Each level is a stage of its own, so level 0 of frame
//! t+1 overlaps level 3 of frame t; every edge is bounded, so memory does not grow with the sequence.

use std::sync::Arc;

use drape_pipeline::{Graph, PipelineError, SinkSpec, Spec};

use crate::encode::EncodeConditions;
use crate::frame::DrapedFrame;
use crate::graph_file::{AfterSkin, GraphShape, default_after_skin};
use crate::level::PyramidLevelStage;
use crate::output::OutputKind;
use crate::plugin::ProcessStage;
use crate::pose_body::PoseBody;
use crate::post::PostProcess;
use crate::pyramids::ModelSet;
use crate::read_motion::{MotionSource, RunLog, SharedLog};
use crate::sequence::{RunOptions, Sequence, SequenceSpec};
use crate::sinks::cache::CacheSink;
use crate::sinks::completion::{CompletedSequence, Completion};
use crate::sinks::metrics::MetricsSink;
use crate::sinks::per_sequence::PerSequence;
use crate::sinks::preview::PreviewSink;
use crate::skin::ReconstructSkin;

/// The graph's shape: capacities, workers and the post-processing settings.
#[derive(Clone, Debug)]
pub struct GraphOptions {
    /// Edge capacities and the parallel stages' workers (pose, encode, post); the levels and skinning
    /// run one each.
    pub shape: GraphShape,
    /// USD value clips of this many frames; `None`: one layer per cache.
    pub clip_frames: Option<usize>,
    /// Frames on each preview sheet.
    pub preview_frames: usize,
    /// Push garment vertices inside the body out to this distance (m); `None`: leave them.
    pub push_out: Option<f32>,
    /// Count the garment vertices inside the body after the push-out too (for a quality report).
    pub recount_inside: bool,
    /// A farm chunk of a one-sequence run (`crate::farm`); `None`: every frame is written.
    pub chunk: Option<ChunkWindow>,
    /// The stages after skin, in order: post and any external-process stages.
    pub after_skin: Vec<AfterSkin>,
    /// Every draped frame, in order, to this channel as well (a library caller streaming the frames,
    /// the Python package's iterator); a full channel holds the graph back, a dropped receiver stops it.
    pub tap: Option<crossbeam_channel::Sender<DrapedFrame>>,
}

/// The sink of [`GraphOptions::tap`].
struct TapSink(crossbeam_channel::Sender<DrapedFrame>);

impl drape_pipeline::Sink for TapSink {
    type In = DrapedFrame;
    fn write(&mut self, _meta: &drape_pipeline::FrameMeta, f: &DrapedFrame) -> Result<(), drape_pipeline::StageError> {
        self.0
            .send(f.clone())
            .map_err(|_| drape_pipeline::StageError::new("the caller stopped reading the frames"))
    }
}

/// A farm task's share of a shot. The sequence streams these frames plus one on each side where the
/// shot has them: those context frames are never written, but they are the neighbours that the USD
/// velocities (central differences) and the jitter (second differences) of the chunk's first and last
/// frames need, so a chunk holds exactly the bits a run of the whole shot writes for its frames.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChunkWindow {
    /// The motion frames written, `A..B`.
    pub frames: std::ops::Range<usize>,
    /// The value-clip index of the chunk in the shot (USD `chunk_NNNNN`; `clip_frames` frames each).
    pub clip: usize,
}

impl Default for GraphOptions {
    fn default() -> Self {
        GraphOptions {
            shape: GraphShape::default(),
            clip_frames: None,
            preview_frames: 8,
            push_out: Some(0.004),
            recount_inside: false,
            chunk: None,
            after_skin: default_after_skin(),
            tap: None,
        }
    }
}

/// A built drape graph and what reports on it.
pub struct DrapeRun {
    pub graph: Graph,
    pub log: SharedLog,
    pub completion: Arc<Completion>,
}

/// Called when a sequence's outputs are all final (a batch writes the item's manifest).
pub type OnComplete = Box<dyn Fn(&Sequence, &CompletedSequence) -> Result<(), crate::error::BoxError> + Send + Sync>;

/// The per-worker copies of the models (burn modules clone cheaply; parameters are shared).
fn worker_models(set: &Option<Arc<ModelSet>>) -> [Option<(drape_model::Pyramid, drape_model::PyramidConfig)>; 2] {
    use drape_body::garment::TopologyKind;
    match set {
        None => [None, None],
        Some(s) => [s.get(TopologyKind::Body).cloned(), s.get(TopologyKind::Skirt).cloned()],
    }
}

pub fn build(
    specs: Vec<SequenceSpec>,
    opts: RunOptions,
    g: &GraphOptions,
    on_complete: Option<OnComplete>,
) -> Result<DrapeRun, PipelineError> {
    let log: SharedLog = Arc::new(std::sync::Mutex::new(RunLog::default()));
    // Only the sinks some output needs; each attached one reports every sequence to `completion`.
    let wants = |f: fn(OutputKind) -> bool| specs.iter().flat_map(|s| &s.outputs).any(|o| f(o.kind()));
    let (caches, previews) = (wants(OutputKind::is_cache), wants(|k| k == OutputKind::Png));
    let completion = Completion::new(1 + caches as usize + previews as usize, on_complete);
    let model = opts.model.clone();
    let levels = match &model {
        None => 0,
        Some(set) => {
            use drape_body::garment::TopologyKind;
            let n = |k| set.get(k).map_or(0, |(_, c)| c.levels.len());
            n(TopologyKind::Body).max(n(TopologyKind::Skirt))
        }
    };
    let cap = g.shape.capacity.max(1);
    let w = |n: usize| n.max(1);
    let source = MotionSource::new(specs, opts, log.clone());
    let mut b = Graph::source("read", source)
        .transform(Spec::new("pose").workers(w(g.shape.pose_workers)).capacity(cap), |_| {
            PoseBody
        });
    if let Some(set) = &model {
        let device = set.device.clone();
        let m = model.clone();
        b = b.transform(
            Spec::new("encode").workers(w(g.shape.encode_workers)).capacity(cap),
            move |_| EncodeConditions {
                models: worker_models(&m),
                device: device.clone(),
            },
        );
        for level in 0..levels {
            let device = set.device.clone();
            let m = model.clone();
            b = b.transform(Spec::new(format!("level{level}")).workers(1).capacity(cap), move |_| {
                PyramidLevelStage {
                    level,
                    models: worker_models(&m),
                    device: device.clone(),
                }
            });
        }
    }
    let m = model.clone();
    let (push_out, recount) = (g.push_out, g.recount_inside);
    let mut b = b.transform(Spec::new("skin").workers(1).capacity(cap), move |_| ReconstructSkin {
        models: worker_models(&m),
    });
    for stage in &g.after_skin {
        b = match stage {
            AfterSkin::Post => b.transform(
                Spec::new("post").workers(w(g.shape.post_workers)).capacity(cap),
                move |_| PostProcess { push_out, recount },
            ),
            AfterSkin::Custom(c) => {
                let c = c.clone();
                b.transform(
                    Spec::new(c.name.clone()).workers(w(c.workers)).capacity(cap),
                    move |ctx| c.transform(ctx.worker),
                )
            }
            AfterSkin::Process(spec) => {
                let spec = Arc::new(spec.clone());
                b.transform(
                    Spec::new(spec.name.clone()).workers(w(spec.workers)).capacity(cap),
                    move |ctx| ProcessStage::new(spec.clone(), ctx.worker, ctx.cancel.clone()),
                )
            }
        };
    }
    let mut sinks = b.sink(
        SinkSpec::new("metrics").capacity(cap),
        PerSequence::new(
            MetricsSink::new(g.chunk.as_ref().map(|c| c.frames.clone())),
            completion.clone(),
        ),
    );
    if caches {
        sinks = sinks.sink(
            SinkSpec::new("cache").capacity(cap),
            PerSequence::new(
                CacheSink::new(g.clip_frames).with_chunk(g.chunk.clone()),
                completion.clone(),
            ),
        );
    }
    if previews {
        sinks = sinks.sink(
            SinkSpec::new("preview").capacity(cap),
            PerSequence::new(PreviewSink::new(g.preview_frames), completion.clone()),
        );
    }
    if let Some(tx) = &g.tap {
        sinks = sinks.sink(SinkSpec::new("tap").capacity(cap), TapSink(tx.clone()));
    }
    let graph = sinks.build()?;
    Ok(DrapeRun { graph, log, completion })
}
