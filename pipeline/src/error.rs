//! Errors of stages and of a whole run.

use std::error::Error;
use std::fmt;

use crate::frame::FrameMeta;

/// An error raised by a stage's own code. Wraps any error or message; the runtime adds the stage name
/// and the frame when it turns this into a [`PipelineError`].
#[derive(Debug)]
pub struct StageError {
    inner: Box<dyn Error + Send + Sync + 'static>,
}

impl StageError {
    /// From a message (`&str`, `String`) or any error type.
    pub fn new(err: impl Into<Box<dyn Error + Send + Sync + 'static>>) -> Self {
        Self { inner: err.into() }
    }

    /// The wrapped error, for callers that want to downcast it.
    pub fn inner(&self) -> &(dyn Error + Send + Sync + 'static) {
        &*self.inner
    }
}

impl fmt::Display for StageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&self.inner, f)
    }
}

impl Error for StageError {
    fn source(&self) -> Option<&(dyn Error + 'static)> {
        self.inner.source()
    }
}

/// Why a run did not complete.
#[derive(Debug)]
pub enum PipelineError {
    /// A stage returned an error. `frame` is the frame it was working on, if any (None in set-up or
    /// in a sink's finish).
    Stage {
        stage: String,
        frame: Option<FrameMeta>,
        error: StageError,
    },
    /// A stage panicked; the panic was caught and turned into this error.
    Panic {
        stage: String,
        frame: Option<FrameMeta>,
        message: String,
    },
    /// The run was cancelled through its [`crate::CancelToken`] (Ctrl-C) before it finished.
    Cancelled,
    /// The graph was assembled wrongly (zero workers, zero capacity, no sink).
    Build(String),
}

impl PipelineError {
    /// The stage the error came from, if it came from one.
    pub fn stage(&self) -> Option<&str> {
        match self {
            Self::Stage { stage, .. } | Self::Panic { stage, .. } => Some(stage),
            _ => None,
        }
    }

    /// The frame the failing stage was working on, if any.
    pub fn frame(&self) -> Option<FrameMeta> {
        match self {
            Self::Stage { frame, .. } | Self::Panic { frame, .. } => *frame,
            _ => None,
        }
    }
}

fn at(frame: &Option<FrameMeta>) -> String {
    match frame {
        Some(m) => format!(" at {m}"),
        None => String::new(),
    }
}

impl fmt::Display for PipelineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Stage { stage, frame, error } => write!(f, "stage '{stage}' failed{}: {error}", at(frame)),
            Self::Panic { stage, frame, message } => write!(f, "stage '{stage}' panicked{}: {message}", at(frame)),
            Self::Cancelled => write!(f, "cancelled before the run finished; partial outputs were discarded"),
            Self::Build(why) => write!(f, "invalid graph: {why}"),
        }
    }
}

impl Error for PipelineError {
    fn source(&self) -> Option<&(dyn Error + 'static)> {
        match self {
            Self::Stage { error, .. } => Some(error),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An error with a cause, as a reader's "file X: ..." over the OS's reason.
    #[derive(Debug)]
    struct Reading(std::io::Error);

    impl fmt::Display for Reading {
        fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            write!(f, "reading frames.bin")
        }
    }

    impl Error for Reading {
        fn source(&self) -> Option<&(dyn Error + 'static)> {
            Some(&self.0)
        }
    }

    #[test]
    fn the_cause_chain_survives_the_stage_and_the_run() {
        let io = std::io::Error::new(std::io::ErrorKind::StorageFull, "no space left on device");
        let e = PipelineError::Stage {
            stage: "write".into(),
            frame: None,
            error: StageError::new(Reading(io)),
        };
        // What `anyhow`'s `{:#}` and every error reporter walk: each link's own message.
        let mut chain = vec![e.to_string()];
        let mut next = e.source();
        while let Some(s) = next {
            chain.push(s.to_string());
            next = s.source();
        }
        assert_eq!(
            chain,
            [
                "stage 'write' failed: reading frames.bin",
                "reading frames.bin",
                "no space left on device"
            ]
        );
        assert!(StageError::new("a message").source().is_none());
    }
}
