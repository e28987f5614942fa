//! `drape batch JOB.toml`: many motions × garments × samples through one graph, resumable. The job file
//! format is documented in drape_stages::batch and shown in samples/jobs/example.toml.

use std::path::PathBuf;

use drape_stages::batch::{Job, run_batch};
use drape_stages::pipeline::PipelineError;
use drape_stages::summary;

use super::Ctx;
use crate::progress::run_graph;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The job file (TOML).
    pub job: PathBuf,
    /// Run every item again, even those complete from an earlier run.
    #[arg(long)]
    pub force: bool,
}

pub fn run(a: Args, ctx: &Ctx) -> anyhow::Result<()> {
    let job = Job::read(&a.job)?;
    // The body and models before the out folder is touched: a bad setting leaves nothing.
    let prepared = job
        .config
        .prepare()
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.job.display()))?;
    if let (Some(w), false) = (&prepared.warning, ctx.quiet) {
        eprintln!("warning: {w}");
    }
    let announce = |skipped: usize, todo: usize| {
        if !ctx.quiet {
            println!(
                "{}: {} items, {skipped} complete from an earlier run, {todo} to drape",
                a.job.display(),
                job.items().len()
            );
        }
    };
    let outcome = run_batch(&job, a.force, prepared, announce, |g| {
        run_graph(g, ctx, "batch").map_err(|e| match e.downcast::<PipelineError>() {
            Ok(p) => p,
            Err(e) => PipelineError::Build(e.to_string()),
        })
    })
    .map_err(anyhow::Error::msg)?;
    if outcome.cleaned > 0 && !ctx.quiet {
        eprintln!(
            "removed {} temporary file(s) an interrupted run left in {}",
            outcome.cleaned,
            job.out.display()
        );
    }
    if !ctx.quiet {
        println!("{:<32} status", "item");
        for m in &outcome.skipped {
            println!("{:<32} complete from an earlier run", m.item);
        }
        for d in &outcome.done {
            println!("{:<32} draped", d.name);
        }
        for f in &outcome.failed {
            println!("{:<32} FAILED: {}", f.sequence, f.message);
        }
        print!("{}", summary::table(&outcome.done));
    }
    // The graph's error keeps its type (a cancelled run exits 130); then the failed items'.
    if let Some(e) = outcome.error() {
        return Err(match outcome.run {
            Err(p) => p.into(),
            Ok(_) => anyhow::anyhow!(e),
        });
    }
    match &outcome.report {
        None => Ok(()),
        Some(r) => super::judged(
            r.as_ref().map_err(|e| anyhow::anyhow!("{e}"))?,
            &job.job_report_path(),
            ctx.quiet,
        ),
    }
}
