//! The default body (built from MakeHuman by `drape body build`), embedded in the binary so that drape
//! runs from any directory without `samples/` or `../shared`; and loading of a body by path.

use std::path::Path;

use crate::file::{self, BodyFileError};
use crate::model::BodyModel;
use crate::smpl_npz::{self, SmplLoadError};

/// `samples/body/default.dbody` as committed.
pub static DEFAULT_BODY: &[u8] = include_bytes!("../../samples/body/default.dbody");

#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error(transparent)]
    File(#[from] BodyFileError),
    #[error(transparent)]
    Smpl(#[from] SmplLoadError),
}

/// The embedded default body.
pub fn default_body() -> Result<BodyModel, BodyFileError> {
    Ok(file::from_bytes(Path::new("<embedded samples/body/default.dbody>"), DEFAULT_BODY)?.0)
}

/// A body by path (`.dbody`, or a user's SMPL `.npz`), or the default one.
pub fn load_body(path: Option<&Path>) -> Result<BodyModel, LoadError> {
    match path {
        None => Ok(default_body()?),
        Some(p) if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("npz")) => Ok(smpl_npz::load(p)?),
        Some(p) => Ok(file::read(p)?.0),
    }
}
