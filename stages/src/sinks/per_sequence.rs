//! The lifecycle every sink of the drape graph shares, written once: frames arrive in order, a
//! sequence at a time; its first frame opens what the sink writes for it, every frame is written,
//! its last frame finishes it and reports the files (and figures) to the [`Completion`]; an error, a
//! cancelled run or a new sequence before the last frame aborts what was open (writers leave nothing
//! under a final name). A sink says only what it does per sequence ([`SequenceSink`]).

use std::path::PathBuf;
use std::sync::Arc;

use drape_pipeline::{FrameMeta, Sink, StageError};

use crate::frame::DrapedFrame;
use crate::sequence::Sequence;
use crate::sinks::completion::Completion;
use crate::sinks::metrics::SequenceMetrics;

/// Why a sink could not write a sequence's outputs (the adapter adds the sequence's name).
#[derive(Debug, thiserror::Error)]
pub enum SinkError {
    /// A cache writer failed at one frame.
    #[error("frame {frame}: {source}")]
    Frame {
        frame: usize,
        #[source]
        source: drape_formats::cache::CacheError,
    },
    /// A cache could not be opened or finished.
    #[error(transparent)]
    Cache(#[from] drape_formats::cache::CacheError),
    /// A preview sheet could not be written (the message carries the OS reason).
    #[error("preview {sheet}{}", with_reason(sheet))]
    Preview { sheet: drape_formats::preview::SheetError },
}

/// `": REASON"` from an error's source (the OS's or the encoder's), which the sheet's own message
/// leaves out.
fn with_reason(e: &dyn std::error::Error) -> String {
    e.source().map(|s| format!(": {s}")).unwrap_or_default()
}

/// What a sink writes for one sequence; name the frame in an error where it matters.
pub trait SequenceSink: Send + 'static {
    /// What is open for one sequence (files, buffers).
    type Open: Send;
    /// The sequence's first frame is about to be written.
    fn open(&mut self, seq: &Sequence) -> Result<Self::Open, SinkError>;
    fn write(&mut self, open: &mut Self::Open, meta: &FrameMeta, f: &DrapedFrame) -> Result<(), SinkError>;
    /// The last frame was written: complete the outputs; the files written and any figures.
    fn finish(&mut self, open: Self::Open, seq: &Sequence) -> Result<Finished, SinkError>;
    /// Remove what `open` wrote (called on an error, a cancelled run, or a sequence cut short).
    fn abort(&mut self, open: Self::Open) {
        drop(open);
    }
}

/// A finished sequence's share of its outputs.
#[derive(Default)]
pub struct Finished {
    pub files: Vec<PathBuf>,
    pub metrics: Option<SequenceMetrics>,
}

impl Finished {
    pub fn files(files: Vec<PathBuf>) -> Finished {
        Finished { files, metrics: None }
    }
}

/// A [`SequenceSink`] as a graph sink.
pub struct PerSequence<S: SequenceSink> {
    sink: S,
    completion: Arc<Completion>,
    /// (sequence id, what is open for it).
    open: Option<(u64, S::Open)>,
}

impl<S: SequenceSink> PerSequence<S> {
    pub fn new(sink: S, completion: Arc<Completion>) -> PerSequence<S> {
        PerSequence {
            sink,
            completion,
            open: None,
        }
    }
}

impl<S: SequenceSink> Sink for PerSequence<S> {
    type In = DrapedFrame;

    fn write(&mut self, meta: &FrameMeta, f: &DrapedFrame) -> Result<(), StageError> {
        let seq = &f.seq;
        let fail = |e: SinkError| StageError::new(format!("{}: {e}", seq.name()));
        if self.open.as_ref().is_none_or(|(id, _)| *id != seq.id) {
            Sink::abort(self);
            self.open = Some((seq.id, self.sink.open(seq).map_err(fail)?));
        }
        let (_, open) = self.open.as_mut().expect("opened above");
        if let Err(e) = self.sink.write(open, meta, f) {
            Sink::abort(self);
            return Err(fail(e));
        }
        if meta.last {
            let (_, open) = self.open.take().expect("open");
            let done = self.sink.finish(open, seq).map_err(fail)?;
            self.completion.report(seq, done.files, done.metrics)?;
        }
        Ok(())
    }

    fn abort(&mut self) {
        if let Some((_, open)) = self.open.take() {
            self.sink.abort(open);
        }
    }
}
