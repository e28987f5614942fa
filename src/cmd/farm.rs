//! `drape farm`: split a batch into render-farm tasks.

use super::{Ctx, Pending, not_built};

pub type Args = Pending;

pub fn run(_args: Args, _ctx: &Ctx) -> anyhow::Result<()> {
    not_built("farm", "split a batch into render-farm tasks")
}
