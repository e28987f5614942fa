//! `drape demo`: the runtime demo graph on the embedded defaults (no input files, no output files).

use drape_stages::demo::{DemoConfig, demo_graph};

use super::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Number of synthetic sequences.
    #[arg(long, default_value_t = 2)]
    sequences: u32,
    /// Frames per sequence.
    #[arg(long, default_value_t = 120)]
    frames: u32,
    /// Workers per pyramid-level stage.
    #[arg(long, default_value_t = 2)]
    workers: usize,
    /// Capacity of every edge between stages.
    #[arg(long, default_value_t = 4)]
    capacity: usize,
}

pub fn run(args: Args, ctx: &Ctx) -> anyhow::Result<()> {
    let config = DemoConfig {
        sequences: args.sequences,
        frames: args.frames,
        workers: args.workers,
        capacity: args.capacity,
        ..DemoConfig::default()
    };
    let (graph, summary) = demo_graph(&config)?;
    let bound = graph.max_in_flight();
    crate::progress::run_graph(graph, ctx, "demo")?;
    let s = summary();
    if !ctx.quiet {
        println!(
            "demo: {} frames draped through 8 stages; at most {bound} frames in flight; mean height {:.6} m; \
             mean vertex acceleration {:.3} m/s²",
            s.frames, s.mean_height, s.mean_acceleration
        );
    }
    Ok(())
}
