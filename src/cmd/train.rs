//! `drape train`: train the pyramid on a simulated data set.

use super::{Ctx, Pending, not_built};

pub type Args = Pending;

pub fn run(_args: Args, _ctx: &Ctx) -> anyhow::Result<()> {
    not_built("train", "train the pyramid on a simulated data set")
}
