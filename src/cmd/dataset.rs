//! `drape dataset`: simulate many sequences into a data set.

use super::{Ctx, Pending, not_built};

pub type Args = Pending;

pub fn run(_args: Args, _ctx: &Ctx) -> anyhow::Result<()> {
    not_built("dataset", "simulate many sequences into a data set")
}
