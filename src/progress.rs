//! Running a graph from the CLI: a progress bar on a terminal, the summary table afterwards.

use std::io::IsTerminal;

use drape_stages::pipeline::{Graph, RunReport, Snapshot};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::cmd::Ctx;

/// Run `graph`, drawing a progress bar when stderr is a terminal and `--quiet` is off, and print the
/// per-stage summary (naming the bottleneck) to stderr unless quiet.
pub fn run_graph(graph: Graph, ctx: &Ctx, what: &str) -> anyhow::Result<RunReport> {
    let draw = !ctx.quiet && std::io::stderr().is_terminal();
    // Made at the first snapshot, which knows the frame total, so the bar never shows "0/0".
    let mut bar: Option<ProgressBar> = None;
    let update = |s: &Snapshot| {
        if !draw {
            return;
        }
        let bar = bar.get_or_insert_with(|| {
            let bar = ProgressBar::with_draw_target(s.total_frames, ProgressDrawTarget::stderr());
            bar.set_style(
                ProgressStyle::with_template(
                    "{msg} [{elapsed_precise}] {wide_bar} {pos}/{len} frames ({per_sec}, eta {eta})",
                )
                .expect("static template")
                .progress_chars("=> "),
            );
            bar.set_message(what.to_string());
            bar
        });
        bar.set_position(s.frames_done);
    };
    let result = graph.run_with(&ctx.cancel, update);
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    let report = result?;
    if !ctx.quiet {
        eprintln!("{report}");
    }
    Ok(report)
}
