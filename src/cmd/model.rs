//! `drape model`: inspect network configs and checkpoints.

use super::{Ctx, Pending, not_built};

pub type Args = Pending;

pub fn run(_args: Args, _ctx: &Ctx) -> anyhow::Result<()> {
    not_built("model", "inspect network configs and checkpoints")
}
