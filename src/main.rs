//! `drape`: the command-line interface. Parse, build the graph, run, report; nothing else lives here.

mod cmd;
mod progress;

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use drape_stages::pipeline::{CancelToken, PipelineError};

#[derive(Parser, Debug)]
#[command(name = "drape", version, about, long_about = None, propagate_version = true)]
struct Cli {
    /// No progress bar and no summary; errors are still printed.
    #[arg(long, short, global = true)]
    quiet: bool,

    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the demo graph on the embedded defaults (a synthetic sequence through the staged runtime).
    Demo(cmd::demo::Args),
    /// Drape a motion end to end into USD, glTF and PC2 caches.
    Run(cmd::run::Args),
    /// Drape many sequences × garments × samples from a job file, resumably.
    Batch(cmd::batch::Args),
    /// Graph files: check one and print the graph it builds.
    Graph(cmd::graph::Args),
    /// Body model: build the default body from MakeHuman assets, pose it on a motion.
    Body(cmd::body::Args),
    /// Garment templates: make the built-in ones, register your own OBJ.
    Garment(cmd::garment::Args),
    /// UV atlas images: encode a frame, measure round trips.
    Uv(cmd::uv::Args),
    /// Network configs and checkpoints: parameter counts, inspection.
    Model(cmd::model::Args),
    /// Simulate cloth on a motion (the reference simulator for ground truth).
    Simulate(cmd::simulate::Args),
    /// Simulate many sequences into a training data set.
    Dataset(cmd::dataset::Args),
    /// Train the pyramid networks on a data set.
    Train(cmd::train::Args),
    /// Evaluate drapes against ground truth (V2V, Chamfer, collisions, ...).
    Eval(cmd::eval::Args),
    /// Render-farm jobs: a batch as an OpenJD job bundle (AWS Deadline Cloud) of chunk tasks.
    Farm(cmd::farm::Args),
    /// A farm task: drape one frame chunk of one item of a batch job.
    Chunk(cmd::chunk::Args),
    /// A farm job's last step: assemble items from their chunks, write the summary.
    Stitch(cmd::stitch::Args),
    /// Render posed or draped frames to a PNG contact sheet.
    Preview(cmd::preview::Args),
}

fn main() -> ExitCode {
    drape_stages::memory::single_malloc_arena();
    drape_stages::model::backend::keep_large_buffers();
    let cli = Cli::parse();
    // The signal's own token, and the commands' child of it: a failing graph cancels the commands'
    // token to stop its stages, which must not read as a signal (exit 130) here.
    let signalled = CancelToken::new();
    let cancel = signalled.child();
    // The commands that poll the token stop cleanly (stages stop, sinks discard partial output); the
    // others (quick, or not yet cancellable) exit at once rather than ignore the signal.
    let polls = matches!(
        cli.command,
        Command::Run(_)
            | Command::Batch(_)
            | Command::Chunk(_)
            | Command::Stitch(_)
            | Command::Dataset(_)
            | Command::Demo(_)
            | Command::Eval(_)
            | Command::Simulate(_)
            | Command::Train(_)
    );
    {
        // Ctrl-C, SIGTERM (what farm schedulers and Kubernetes send first) and SIGHUP cancel
        // (ctrlc's `termination` feature).
        let signalled = signalled.clone();
        let handler = move || {
            if polls {
                signalled.cancel();
            } else {
                // No writer gets to drop on an exit: remove their temporaries first.
                drape_stages::formats::atomic::remove_live_temporaries();
                eprintln!("error: cancelled");
                std::process::exit(130);
            }
        };
        if let Err(e) = ctrlc::set_handler(handler) {
            eprintln!("warning: Ctrl-C will not cancel cleanly: {e}");
        }
    }
    let ctx = cmd::Ctx {
        quiet: cli.quiet,
        cancel,
    };
    let result = match cli.command {
        Command::Demo(a) => cmd::demo::run(a, &ctx),
        Command::Run(a) => cmd::run::run(a, &ctx),
        Command::Batch(a) => cmd::batch::run(a, &ctx),
        Command::Graph(a) => cmd::graph::run(a, &ctx),
        Command::Body(a) => cmd::body::run(a, &ctx),
        Command::Garment(a) => cmd::garment::run(a, &ctx),
        Command::Uv(a) => cmd::uv::run(a, &ctx),
        Command::Model(a) => cmd::model::run(a, &ctx),
        Command::Simulate(a) => cmd::simulate::run(a, &ctx),
        Command::Dataset(a) => cmd::dataset::run(a, &ctx),
        Command::Train(a) => cmd::train::run(a, &ctx),
        Command::Eval(a) => cmd::eval::run(a, &ctx),
        Command::Farm(a) => cmd::farm::run(a, &ctx),
        Command::Chunk(a) => cmd::chunk::run(a, &ctx),
        Command::Stitch(a) => cmd::stitch::run(a, &ctx),
        Command::Preview(a) => cmd::preview::run(a, &ctx),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", error_chain(&err));
            // 130 is the shell's code for "ended by SIGINT", what scripts expect after Ctrl-C (a
            // SIGTERM exits the same way: the handler does not say which signal came).
            // A signal came, whatever error its cancel surfaced as (a data set's items each run a
            // graph of their own, and the run then reports the items it lost).
            let cancelled = signalled.is_cancelled()
                || err
                    .downcast_ref::<PipelineError>()
                    .is_some_and(|e| matches!(e, PipelineError::Cancelled));
            let quality = err.downcast_ref::<cmd::QualityFailed>().is_some();
            ExitCode::from(if cancelled {
                130
            } else if quality {
                3
            } else {
                1
            })
        }
    }
}

/// The error and its causes, each cause only when its text is not already in the message (pipeline and
/// stage errors quote their source, so `{:#}` would print it twice).
fn error_chain(err: &anyhow::Error) -> String {
    let mut msg = err.to_string();
    for cause in err.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}
