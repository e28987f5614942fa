//! Errors the stages' error enums share.

use std::path::{Path, PathBuf};

/// An I/O error at a file or folder, printed as `PATH: REASON`.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct PathIo {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

impl PathIo {
    /// For `map_err`: the error at `path`.
    pub fn at(path: &Path) -> impl FnOnce(std::io::Error) -> PathIo + '_ {
        move |source| PathIo {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// The error of code that callers write (a custom stage, a completion hook): any error type, so an
/// implementation can use `?` on its own errors, and `"message".into()` or `format!(..).into()`
/// for a plain message. Shown with its `Display`, after the stage and frame it happened in.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;
