//! `drape run`: drape a motion end to end into USD, glTF and PC2 caches.

use super::{Ctx, Pending, not_built};

pub type Args = Pending;

pub fn run(_args: Args, _ctx: &Ctx) -> anyhow::Result<()> {
    not_built("run", "drape a motion end to end into USD, glTF and PC2 caches")
}
