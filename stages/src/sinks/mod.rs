//! The sinks of the drape graph, one per file: animation caches (USD, glTF, PC2, OBJ frame folders),
//! preview contact sheets and the run's metrics. A graph attaches only the sinks its outputs need (the
//! metrics always). Every attached sink sees every frame in order and reports each sequence it
//! finishes to the shared [`completion::Completion`], which knows when all of a sequence's outputs are
//! final (batch resume relies on it).

pub mod cache;
pub mod completion;
pub mod metrics;
pub mod per_sequence;
pub mod preview;

pub use completion::{CompletedSequence, Completion};
pub use metrics::SequenceMetrics;
pub use per_sequence::{Finished, PerSequence, SequenceSink};
