//! `drape eval`: measure V2V, Chamfer, collisions and more on a data set.

use super::{Ctx, Pending, not_built};

pub type Args = Pending;

pub fn run(_args: Args, _ctx: &Ctx) -> anyhow::Result<()> {
    not_built("eval", "measure V2V, Chamfer, collisions and more on a data set")
}
