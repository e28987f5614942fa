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
