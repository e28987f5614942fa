//! `drape body`: build the default body, pose it on a motion.

use super::{Ctx, Pending, not_built};

pub type Args = Pending;

pub fn run(_args: Args, _ctx: &Ctx) -> anyhow::Result<()> {
    not_built("body", "build the default body, pose it on a motion")
}
