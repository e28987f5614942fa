//! `drape uv`: encode UV images, measure UV round trips.

use super::{Ctx, Pending, not_built};

pub type Args = Pending;

pub fn run(_args: Args, _ctx: &Ctx) -> anyhow::Result<()> {
    not_built("uv", "encode UV images, measure UV round trips")
}
