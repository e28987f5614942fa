//! `drape batch`: drape many sequences from a job file, resumably.

use super::{Ctx, Pending, not_built};

pub type Args = Pending;

pub fn run(_args: Args, _ctx: &Ctx) -> anyhow::Result<()> {
    not_built("batch", "drape many sequences from a job file, resumably")
}
