//! `drape preview`: render posed or draped frames to a PNG contact sheet.

use super::{Ctx, Pending, not_built};

pub type Args = Pending;

pub fn run(_args: Args, _ctx: &Ctx) -> anyhow::Result<()> {
    not_built("preview", "render posed or draped frames to a PNG contact sheet")
}
