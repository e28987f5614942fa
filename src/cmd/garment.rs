//! `drape garment`: make built-in garment templates, register a garment OBJ.

use super::{Ctx, Pending, not_built};

pub type Args = Pending;

pub fn run(_args: Args, _ctx: &Ctx) -> anyhow::Result<()> {
    not_built("garment", "make built-in garment templates, register a garment OBJ")
}
