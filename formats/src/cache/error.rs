//! The one error type of the cache writers: every variant names the file, and where it applies the frame
//! and the field, so a farm log says exactly what went wrong.

use std::path::PathBuf;

/// Why a cache could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    /// An OS-level failure (unwritable path, disk full, ...) while touching `path`.
    #[error("{path}: {what}: {source}")]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// An OS-level failure while writing one frame's `field` (disk full mid-sequence, ...).
    #[error("{path}: frame {frame}, field '{field}': {what}: {source}")]
    FrameIo {
        path: PathBuf,
        frame: u64,
        field: &'static str,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// A value that no cache may hold (NaN or infinite coordinate).
    #[error("{path}: frame {frame}, mesh '{mesh}', field '{field}', element {index}: non-finite value {value}")]
    NonFinite {
        path: PathBuf,
        frame: u64,
        mesh: String,
        field: &'static str,
        index: usize,
        value: f32,
    },
    /// A frame whose array lengths do not match the topology fixed at `create` (topology changed mid-sequence).
    #[error("{path}: frame {frame}, mesh '{mesh}', field '{field}': expected {expected} elements, got {got}")]
    Shape {
        path: PathBuf,
        frame: u64,
        mesh: String,
        field: &'static str,
        expected: usize,
        got: usize,
    },
    /// Inconsistent set-up (bad topology, bad names, wrong number of meshes, ...).
    #[error("{path}: {field}: {message}")]
    Invalid {
        path: PathBuf,
        field: &'static str,
        message: String,
    },
    /// A file being read is not what its extension claims.
    #[error("{path}: {field}: {message}")]
    Format {
        path: PathBuf,
        field: &'static str,
        message: String,
    },
}

impl From<crate::atomic::WriteError> for CacheError {
    fn from(e: crate::atomic::WriteError) -> Self {
        CacheError::Io {
            path: e.path,
            what: e.what,
            source: e.source,
        }
    }
}

impl CacheError {
    pub(crate) fn io(path: impl Into<PathBuf>, what: &'static str, source: std::io::Error) -> Self {
        CacheError::Io {
            path: path.into(),
            what,
            source,
        }
    }

    /// Adds the frame and field to an I/O error raised while writing that frame.
    pub(crate) fn at_frame(self, frame: u64, field: &'static str) -> Self {
        match self {
            CacheError::Io { path, what, source } => CacheError::FrameIo {
                path,
                frame,
                field,
                what,
                source,
            },
            other => other,
        }
    }

    /// The error every call returns after an I/O failure left a file in an unknown state.
    pub(crate) fn failed_earlier(path: impl Into<PathBuf>, frame: u64) -> Self {
        CacheError::invalid(
            path,
            "state",
            format!("an earlier write failed at frame {frame}; abort this cache"),
        )
    }

    pub(crate) fn invalid(path: impl Into<PathBuf>, field: &'static str, message: impl Into<String>) -> Self {
        CacheError::Invalid {
            path: path.into(),
            field,
            message: message.into(),
        }
    }
}

pub type CacheResult<T> = Result<T, CacheError>;
