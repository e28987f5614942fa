//! `drape simulate`: simulate cloth on a motion for ground truth.

use super::{Ctx, Pending, not_built};

pub type Args = Pending;

pub fn run(_args: Args, _ctx: &Ctx) -> anyhow::Result<()> {
    not_built("simulate", "simulate cloth on a motion for ground truth")
}
