//! Assembling a graph and running it.

use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, bounded};

use crate::cancel::CancelToken;
use crate::edge::{self, Stopped};
use crate::error::{PipelineError, StageError};
use crate::frame::{Envelope, FrameMeta};
use crate::metrics::{RunReport, Snapshot, StageCounters, StageInfo, StageKind};
use crate::reorder::{Reorder, Window};
use crate::stage::{Sink, Source, Transform};

/// How a transform stage runs: its name, worker count and the capacity of its input edge.
#[derive(Clone, Debug)]
pub struct Spec {
    name: String,
    workers: usize,
    capacity: usize,
}

impl Spec {
    /// One worker, input edge capacity 4.
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            workers: 1,
            capacity: 4,
        }
    }
    pub fn workers(mut self, workers: usize) -> Self {
        self.workers = workers;
        self
    }
    /// Frames the input edge holds before the producer blocks.
    pub fn capacity(mut self, capacity: usize) -> Self {
        self.capacity = capacity;
        self
    }
}

/// How a sink runs: its name, the capacity of its input edge, and whether it needs frames in order.
#[derive(Clone, Debug)]
pub struct SinkSpec {
    name: String,
    capacity: usize,
    ordered: bool,
}

impl SinkSpec {
    /// Ordered, input edge capacity 4.
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            capacity: 4,
            ordered: true,
        }
    }
    pub fn capacity(mut self, capacity: usize) -> Self {
        self.capacity = capacity;
        self
    }
    /// Frames arrive as they finish, not in (sequence, frame) order (counters, metrics).
    pub fn unordered(mut self) -> Self {
        self.ordered = false;
        self
    }
}

/// Handed to a transform's factory for each worker it creates.
#[derive(Clone, Debug)]
pub struct WorkerContext {
    /// This worker's index, 0..workers.
    pub worker: usize,
    pub workers: usize,
    /// Long-running stages may poll this and return early; the runtime checks it between frames.
    pub cancel: CancelToken,
}

/// State one run shares across all its threads.
struct Shared {
    cancel: CancelToken,
    first_error: Mutex<Option<PipelineError>>,
    window: Window,
}

impl Shared {
    /// Record the run's first error and cancel everything. Errors raised after a cancel are
    /// consequences of it, not causes, and are dropped.
    fn fail(&self, error: PipelineError) {
        let mut slot = self.first_error.lock().unwrap_or_else(|e| e.into_inner());
        if slot.is_none() && !self.cancel.is_cancelled() {
            *slot = Some(error);
        }
        drop(slot);
        self.cancel.cancel();
    }
}

/// Where a stage sends its output: the next transform's edge (by value) or every sink's edge (one
/// shared `Arc`, so fan-out never copies a payload). A trait object, because only the sink side
/// needs `T: Sync`, and an enum would demand it of every stage.
trait Deliver<T>: Send {
    fn send(&self, env: Envelope<T>, cancel: &CancelToken, counters: &StageCounters) -> Result<(), Stopped>;
    fn clone_box(&self) -> Outlet<T>;
}

type Outlet<T> = Box<dyn Deliver<T>>;

struct ToNext<T>(Sender<Envelope<T>>);

impl<T: Send + 'static> Deliver<T> for ToNext<T> {
    fn send(&self, env: Envelope<T>, cancel: &CancelToken, counters: &StageCounters) -> Result<(), Stopped> {
        edge::send(&self.0, env, cancel, &counters.blocked_out_ns)
    }
    fn clone_box(&self) -> Outlet<T> {
        Box::new(ToNext(self.0.clone()))
    }
}

struct ToSinks<T>(Vec<Sender<Arc<Envelope<T>>>>);

impl<T: Send + Sync + 'static> Deliver<T> for ToSinks<T> {
    fn send(&self, env: Envelope<T>, cancel: &CancelToken, counters: &StageCounters) -> Result<(), Stopped> {
        let shared = Arc::new(env);
        // The last sink gets the original: once sent, the sender holds no reference that would keep
        // a delivered frame alive (and outside the credit window).
        let (last, rest) = self.0.split_last().expect("a graph has at least one sink");
        for tx in rest {
            edge::send(tx, shared.clone(), cancel, &counters.blocked_out_ns)?;
        }
        edge::send(last, shared, cancel, &counters.blocked_out_ns)
    }
    fn clone_box(&self) -> Outlet<T> {
        Box::new(ToSinks(self.0.clone()))
    }
}

/// Spawns a run's threads; each holds a clone of `alive`, so the run knows when all have ended.
struct Launcher {
    shared: Arc<Shared>,
    handles: Vec<(String, JoinHandle<()>)>,
    alive: Sender<()>,
}

impl Launcher {
    fn spawn(&mut self, name: String, body: impl FnOnce(&Shared) + Send + 'static) {
        let shared = self.shared.clone();
        let alive = self.alive.clone();
        let spawned = std::thread::Builder::new().name(name.clone()).spawn(move || {
            body(&shared);
            drop(alive);
        });
        match spawned {
            Ok(handle) => self.handles.push((name, handle)),
            Err(e) => self
                .shared
                .fail(PipelineError::Build(format!("cannot start a thread for '{name}': {e}"))),
        }
    }
}

type Launch<T> = Box<dyn FnOnce(Outlet<T>, &mut Launcher) + Send>;
type SinkLaunch<T> = Box<dyn FnOnce(Receiver<Arc<Envelope<T>>>, &mut Launcher) + Send>;

fn panic_message(panic: Box<dyn Any + Send>) -> String {
    match panic.downcast::<String>() {
        Ok(s) => *s,
        Err(p) => p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .unwrap_or_else(|| "non-string panic".into()),
    }
}

/// Run user code; a panic becomes an error for `stage` at `frame`.
fn guarded<R>(
    stage: &str,
    frame: Option<FrameMeta>,
    f: impl FnOnce() -> Result<R, StageError>,
) -> Result<R, PipelineError> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(r)) => Ok(r),
        Ok(Err(error)) => Err(PipelineError::Stage {
            stage: stage.to_string(),
            frame,
            error,
        }),
        Err(panic) => Err(PipelineError::Panic {
            stage: stage.to_string(),
            frame,
            message: panic_message(panic),
        }),
    }
}

fn elapsed_ns(t0: Instant) -> u64 {
    t0.elapsed().as_nanos() as u64
}

/// The graph under construction, whose last stage produces `T`. Start with [`Graph::source`].
pub struct GraphBuilder<T> {
    stages: Vec<StageInfo>,
    build_errors: Vec<String>,
    /// Frames the graph can hold so far: source hand + every edge + every worker's hand.
    slots: u64,
    total_frames: Option<u64>,
    launch: Launch<T>,
}

impl<T: Send + 'static> GraphBuilder<T> {
    /// Append a transform stage; `factory` makes one transform per worker.
    pub fn transform<X, F>(mut self, spec: Spec, mut factory: F) -> GraphBuilder<X::Out>
    where
        X: Transform<In = T>,
        F: FnMut(&WorkerContext) -> X + Send + 'static,
    {
        if spec.workers == 0 {
            self.build_errors.push(format!("stage '{}' has 0 workers", spec.name));
        }
        if spec.capacity == 0 {
            self.build_errors
                .push(format!("the edge into '{}' has capacity 0", spec.name));
        }
        let counters = Arc::new(StageCounters::default());
        self.stages.push(StageInfo {
            name: spec.name.clone(),
            kind: StageKind::Transform,
            workers: spec.workers,
            counters: counters.clone(),
        });
        let prev = self.launch;
        let launch: Launch<X::Out> = Box::new(move |outlet, launcher| {
            let (tx, rx) = bounded::<Envelope<T>>(spec.capacity.max(1));
            prev(Box::new(ToNext(tx)), launcher);
            for worker in 0..spec.workers {
                let ctx = WorkerContext {
                    worker,
                    workers: spec.workers,
                    cancel: launcher.shared.cancel.clone(),
                };
                let made = guarded(&spec.name, None, || Ok(factory(&ctx)));
                let transform = match made {
                    Ok(t) => t,
                    Err(e) => {
                        launcher.shared.fail(e);
                        return;
                    }
                };
                let (rx, outlet, counters, name) =
                    (rx.clone(), outlet.clone_box(), counters.clone(), spec.name.clone());
                launcher.spawn(format!("{}#{worker}", spec.name), move |shared| {
                    run_transform(&name, transform, &rx, &*outlet, shared, &counters)
                });
            }
        });
        GraphBuilder {
            stages: self.stages,
            build_errors: self.build_errors,
            slots: self.slots + spec.capacity as u64 + spec.workers as u64,
            total_frames: self.total_frames,
            launch,
        }
    }

    /// Append the first sink; further sinks fan out from the same stage.
    pub fn sink<S: Sink<In = T>>(self, spec: SinkSpec, sink: S) -> SinkSet<T>
    where
        T: Sync,
    {
        SinkSet {
            graph: self,
            sinks: Vec::new(),
            ordered: 0,
            unordered_slots: 0,
            window: None,
        }
        .sink(spec, sink)
    }
}

/// The graph with its sinks; add more with [`SinkSet::sink`], then [`SinkSet::build`].
pub struct SinkSet<T> {
    graph: GraphBuilder<T>,
    sinks: Vec<(usize, SinkLaunch<T>)>,
    ordered: usize,
    unordered_slots: u64,
    window: Option<u64>,
}

impl<T: Send + Sync + 'static> SinkSet<T> {
    pub fn sink<S: Sink<In = T>>(mut self, spec: SinkSpec, sink: S) -> Self {
        if spec.capacity == 0 {
            self.graph
                .build_errors
                .push(format!("the edge into '{}' has capacity 0", spec.name));
        }
        let counters = Arc::new(StageCounters::default());
        self.graph.stages.push(StageInfo {
            name: spec.name.clone(),
            kind: StageKind::Sink,
            workers: 1,
            counters: counters.clone(),
        });
        self.graph.slots += spec.capacity as u64 + 1;
        let order_slot = if spec.ordered {
            self.ordered += 1;
            Some(self.ordered - 1)
        } else {
            self.unordered_slots += spec.capacity as u64 + 1;
            None
        };
        let launch: SinkLaunch<T> = Box::new(move |rx, launcher| {
            let name = spec.name.clone();
            launcher.spawn(name.clone(), move |shared| {
                run_sink(&name, sink, order_slot, &rx, shared, &counters)
            });
        });
        self.sinks.push((spec.capacity.max(1), launch));
        self
    }

    /// Cap the frames in flight between the source and the ordered sinks (the credit window). The
    /// default, the graph's own slot count, never throttles a graph whose stages keep up.
    pub fn max_in_flight(mut self, frames: u64) -> Self {
        self.window = Some(frames.max(1));
        self
    }

    pub fn build(self) -> Result<Graph, PipelineError> {
        let SinkSet {
            graph,
            sinks,
            ordered,
            unordered_slots,
            window,
        } = self;
        if !graph.build_errors.is_empty() {
            return Err(PipelineError::Build(graph.build_errors.join("; ")));
        }
        let window = window.unwrap_or(graph.slots);
        // With an ordered sink every live frame lies in the credit window, but an unordered sink can
        // still hold frames the ordered ones have passed. Without one, every slot holds at most one.
        let max_in_flight = if ordered > 0 {
            window + unordered_slots
        } else {
            graph.slots
        };
        let launch = graph.launch;
        let start: Box<dyn FnOnce(&mut Launcher) + Send> = Box::new(move |launcher| {
            let mut txs = Vec::with_capacity(sinks.len());
            for (capacity, sink_launch) in sinks {
                let (tx, rx) = bounded(capacity);
                txs.push(tx);
                sink_launch(rx, launcher);
            }
            launch(Box::new(ToSinks(txs)), launcher);
        });
        Ok(Graph {
            stages: graph.stages,
            total_frames: graph.total_frames,
            ordered_sinks: ordered,
            window,
            max_in_flight,
            start,
            progress_interval: Duration::from_millis(100),
        })
    }
}

/// A built graph, ready to run once.
pub struct Graph {
    stages: Vec<StageInfo>,
    total_frames: Option<u64>,
    ordered_sinks: usize,
    window: u64,
    max_in_flight: u64,
    start: Box<dyn FnOnce(&mut Launcher) + Send>,
    progress_interval: Duration,
}

impl Graph {
    /// Start a graph at its source stage.
    pub fn source<S: Source>(name: impl Into<String>, source: S) -> GraphBuilder<S::Out> {
        let name = name.into();
        let counters = Arc::new(StageCounters::default());
        let stages = vec![StageInfo {
            name: name.clone(),
            kind: StageKind::Source,
            workers: 1,
            counters: counters.clone(),
        }];
        let total_frames = source.total_frames();
        let launch: Launch<S::Out> = Box::new(move |outlet, launcher| {
            let thread_name = name.clone();
            launcher.spawn(thread_name, move |shared| {
                run_source(&name, source, &*outlet, shared, &counters)
            });
        });
        GraphBuilder {
            stages,
            build_errors: Vec::new(),
            slots: 1,
            total_frames,
            launch,
        }
    }

    /// The most frames that can be alive at once, whatever the stream's length: the bound that
    /// backpressure and the credit window guarantee.
    pub fn max_in_flight(&self) -> u64 {
        self.max_in_flight
    }

    /// How often `run_with` reports progress.
    pub fn progress_interval(mut self, interval: Duration) -> Self {
        self.progress_interval = interval;
        self
    }

    /// Run to completion with a private cancel token and no progress reports.
    pub fn run(self) -> Result<RunReport, PipelineError> {
        self.run_with(&CancelToken::new(), |_| {})
    }

    /// Run to completion. `progress` is called on this thread every progress interval and once at
    /// the end. Cancelling `cancel` (Ctrl-C) stops every stage; sinks then discard partial output.
    pub fn run_with(
        self,
        cancel: &CancelToken,
        mut progress: impl FnMut(&Snapshot),
    ) -> Result<RunReport, PipelineError> {
        let Graph {
            stages,
            total_frames,
            ordered_sinks,
            window,
            start,
            progress_interval,
            ..
        } = self;
        let shared = Arc::new(Shared {
            cancel: cancel.clone(),
            first_error: Mutex::new(None),
            window: Window::new(window, ordered_sinks),
        });
        let (alive, all_ended) = bounded::<()>(0);
        let mut launcher = Launcher {
            shared: shared.clone(),
            handles: Vec::new(),
            alive,
        };
        let t0 = Instant::now();
        start(&mut launcher);
        let Launcher { handles, alive, .. } = launcher;
        drop(alive);

        let snapshot = |elapsed: Duration| {
            let reports: Vec<_> = stages.iter().map(|s| s.report(elapsed)).collect();
            let frames_done = reports
                .iter()
                .filter(|r| r.kind == StageKind::Sink)
                .map(|r| r.frames_out)
                .min()
                .unwrap_or(0);
            Snapshot {
                elapsed,
                total_frames,
                frames_done,
                stages: reports,
            }
        };
        // Nothing is ever sent on `alive`: it disconnects when the last thread ends.
        while let Err(RecvTimeoutError::Timeout) = all_ended.recv_timeout(progress_interval) {
            progress(&snapshot(t0.elapsed()));
        }
        for (name, handle) in handles {
            // Stage code runs under catch_unwind; a panic here came from dropping a payload.
            if let Err(panic) = handle.join() {
                shared.fail(PipelineError::Panic {
                    stage: name,
                    frame: None,
                    message: panic_message(panic),
                });
            }
        }
        let wall = t0.elapsed();
        let last = snapshot(wall);
        progress(&last);

        if let Some(error) = shared.first_error.lock().unwrap_or_else(|e| e.into_inner()).take() {
            return Err(error);
        }
        if cancel.is_cancelled() {
            return Err(PipelineError::Cancelled);
        }
        Ok(RunReport {
            wall,
            frames: last.frames_done,
            stages: last.stages,
        })
    }
}

fn run_source<S: Source>(name: &str, mut source: S, outlet: &dyn Deliver<S::Out>, shared: &Shared, c: &StageCounters) {
    let mut ordinal = 0u64;
    let mut previous: Option<FrameMeta> = None;
    while !shared.cancel.is_cancelled() {
        // Take the credit before reading, so a frame that may not enter yet is not even made.
        let t_wait = Instant::now();
        if !shared.window.admit(ordinal, &shared.cancel) {
            return;
        }
        StageCounters::add(&c.blocked_out_ns, elapsed_ns(t_wait));
        let t0 = Instant::now();
        let next = guarded(name, None, || source.next());
        StageCounters::add(&c.busy_ns, elapsed_ns(t0));
        let (meta, payload) = match next {
            Ok(Some(frame)) => frame,
            Ok(None) => return,
            Err(e) => return shared.fail(e),
        };
        if let Some(prev) = previous.filter(|p| p.order_key() >= meta.order_key()) {
            let why = format!("source emitted {meta} after {prev}: frames must come in (sequence, frame) order");
            return shared.fail(PipelineError::Stage {
                stage: name.into(),
                frame: Some(meta),
                error: StageError::new(why),
            });
        }
        previous = Some(meta);
        StageCounters::add(&c.frames_in, 1);
        if outlet
            .send(Envelope { ordinal, meta, payload }, &shared.cancel, c)
            .is_err()
        {
            return;
        }
        StageCounters::add(&c.frames_out, 1);
        ordinal += 1;
    }
}

fn run_transform<X: Transform>(
    name: &str,
    mut transform: X,
    rx: &Receiver<Envelope<X::In>>,
    outlet: &dyn Deliver<X::Out>,
    shared: &Shared,
    c: &StageCounters,
) {
    while !shared.cancel.is_cancelled() {
        let Some(env) = edge::recv(rx, &shared.cancel, &c.blocked_in_ns) else {
            // The input closed: every frame went through, unless the run was cancelled.
            if !shared.cancel.is_cancelled()
                && let Err(e) = guarded(name, None, || transform.finish())
            {
                shared.fail(e);
            }
            return;
        };
        StageCounters::add(&c.frames_in, 1);
        let Envelope { ordinal, meta, payload } = env;
        let t0 = Instant::now();
        let out = guarded(name, Some(meta), || transform.apply(&meta, payload));
        StageCounters::add(&c.busy_ns, elapsed_ns(t0));
        match out {
            Ok(payload) => {
                if outlet
                    .send(Envelope { ordinal, meta, payload }, &shared.cancel, c)
                    .is_err()
                {
                    return;
                }
                StageCounters::add(&c.frames_out, 1);
            }
            Err(e) => return shared.fail(e),
        }
    }
}

fn run_sink<S: Sink>(
    name: &str,
    mut sink: S,
    order_slot: Option<usize>,
    rx: &Receiver<Arc<Envelope<S::In>>>,
    shared: &Shared,
    c: &StageCounters,
) {
    let mut write = |env: &Envelope<S::In>| -> Result<(), PipelineError> {
        let t0 = Instant::now();
        let written = guarded(name, Some(env.meta), || sink.write(&env.meta, &env.payload));
        StageCounters::add(&c.busy_ns, elapsed_ns(t0));
        StageCounters::add(&c.frames_out, 1);
        written
    };
    let mut reorder = Reorder::new();
    let mut outcome = Ok(());
    while outcome.is_ok() && !shared.cancel.is_cancelled() {
        let Some(env) = edge::recv(rx, &shared.cancel, &c.blocked_in_ns) else {
            break;
        };
        StageCounters::add(&c.frames_in, 1);
        match order_slot {
            None => outcome = write(&env),
            Some(slot) => {
                reorder.push(env.ordinal, env);
                while let Some(env) = reorder.pop() {
                    outcome = write(&env);
                    drop(env);
                    shared.window.advance(slot, reorder.next());
                    if outcome.is_err() {
                        break;
                    }
                }
            }
        }
    }
    if let Err(e) = outcome {
        shared.fail(e);
    }
    if !shared.cancel.is_cancelled() && reorder.held() > 0 {
        // Unreachable unless a stage lost a frame: say so rather than finish with a gap.
        let why = format!(
            "{} frames still waiting for frame ordinal {} at the end",
            reorder.held(),
            reorder.next()
        );
        shared.fail(PipelineError::Stage {
            stage: name.into(),
            frame: None,
            error: StageError::new(why),
        });
    }
    if shared.cancel.is_cancelled() {
        sink.abort();
        return;
    }
    let t0 = Instant::now();
    let finished = guarded(name, None, || sink.finish());
    StageCounters::add(&c.busy_ns, elapsed_ns(t0));
    if let Err(e) = finished {
        sink.abort();
        shared.fail(e);
    }
}
