//! Errors of the model crate: each names the file, part or field it is about.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("model config {origin}: {message}")]
    Config { origin: String, message: String },

    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    #[error(
        "checkpoint {path}: its config does not match the expected one at `{field}` (checkpoint has {found}, expected {expected})"
    )]
    ConfigMismatch {
        path: PathBuf,
        field: String,
        found: String,
        expected: String,
    },

    #[error("checkpoint {path}: {message}")]
    Checkpoint { path: PathBuf, message: String },

    #[error("PyTorch checkpoint {path}: tensor `{key}`: {message}")]
    TorchTensor {
        path: PathBuf,
        key: String,
        message: String,
    },

    #[error("PyTorch checkpoint {path}: {message}")]
    Torch { path: PathBuf, message: String },

    #[error("input `{name}`: {message}")]
    Input { name: String, message: String },

    #[error("device `{name}`: {message}")]
    Device { name: String, message: String },
}
