//! drape-pipeline: the small, generic staged dataflow runtime drape runs on (DESIGN.md §1).
//!
//! A graph is one source, a chain of transforms and a fan-out to one or more sinks, joined by bounded
//! crossbeam channels:
//!
//! ```text
//! source ─[cap]─▶ transform (N workers) ─[cap]─▶ ... ─┬─[cap]─▶ reorder ─▶ sink
//!                                                      └─[cap]─▶ reorder ─▶ sink
//! ```
//!
//! - Backpressure: every edge is bounded and a full edge blocks its producers, so the number of messages
//!   alive at once never exceeds [`Graph::max_in_flight`], whatever the sequence length.
//! - Ordering: the source stamps each message with an ordinal in emission order, which must be
//!   (sequence, frame) order. Multi-worker transforms may finish out of order; an ordered sink restores
//!   the order in a reorder buffer that a credit window at the source keeps bounded.
//! - Errors: the first error or panic in any stage cancels the graph; every stage stops at its next
//!   channel operation; sinks are told to discard partial output; [`Graph::run`] returns that first error
//!   naming the stage and the frame. A [`CancelToken`] (wired to Ctrl-C by the binary) does the same.
//! - Metrics: per stage frames in and out, busy time and time blocked on input and on output; the
//!   [`RunReport`] names the bottleneck stage.
//!
//! Payloads move through transforms by value and reach sinks behind one shared `Arc`: never copied.
//! No domain type lives here: all meaning is in the stages (drape-stages).

mod cancel;
mod edge;
mod error;
mod frame;
mod graph;
mod metrics;
mod reorder;
mod stage;

#[cfg(test)]
mod graph_tests;

pub use cancel::CancelToken;
pub use error::{PipelineError, StageError};
pub use frame::FrameMeta;
pub use graph::{Graph, GraphBuilder, SinkSpec, Spec, WorkerContext};
pub use metrics::{RunReport, Snapshot, StageKind, StageReport};
pub use stage::{FnSink, FnSource, FnTransform, Sink, Source, Transform, sink_fn, source_fn, transform_fn};
