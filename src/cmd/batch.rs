//! `drape batch JOB.toml`: many motions × garments × samples through one graph, resumable. The job file
//! format is documented in drape_stages::batch and shown in samples/jobs/example.toml.

use std::path::PathBuf;

use drape_stages::batch::{Job, OutLock};
use drape_stages::drape;
use drape_stages::sequence::SequenceSpec;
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
    let lock = OutLock::take(&job.out).map_err(anyhow::Error::msg)?;
    let cleaned = lock.clean_temporaries();
    if cleaned > 0 && !ctx.quiet {
        eprintln!(
            "removed {cleaned} temporary file(s) an interrupted run left in {}",
            job.out.display()
        );
    }
    // Resume: skip items whose manifest and files check out.
    let mut todo: Vec<SequenceSpec> = Vec::new();
    let mut skipped = Vec::new();
    for item in job.items() {
        match (a.force, job.check_complete(item)) {
            (false, Ok(m)) => skipped.push(m),
            (_, _) => todo.push(item.clone()),
        }
    }
    if !ctx.quiet {
        println!(
            "{}: {} items, {} complete from an earlier run, {} to drape",
            a.job.display(),
            job.items().len(),
            skipped.len(),
            todo.len()
        );
    }
    let by_name: std::collections::HashMap<String, SequenceSpec> =
        todo.iter().map(|i| (i.name.clone(), i.clone())).collect();
    let manifest_job = job.clone();
    let on_complete: drape::OnComplete = Box::new(move |seq, done| {
        let item = by_name
            .get(seq.name())
            .ok_or_else(|| format!("unknown item {}", seq.name()))?;
        manifest_job.complete_item(item, done)
    });
    let run = drape::build(todo.clone(), prepared.run, &prepared.graph, Some(on_complete))?;
    let result = run_graph(run.graph, ctx, "batch");
    let log = run.log.lock().expect("run log");
    let done = run.completion.completed();
    if !ctx.quiet {
        println!("{:<32} status", "item");
        for m in &skipped {
            println!("{:<32} complete from an earlier run", m.item);
        }
        for d in &done {
            println!("{:<32} draped", d.name);
        }
        for f in &log.failed {
            println!("{:<32} FAILED: {}", f.sequence, f.message);
        }
        print!("{}", summary::table(&done));
    }
    // The job's quality report covers every complete item (a failed one has no shot to judge).
    // Written before the lock is released, and not for a run that was cancelled or broke; its
    // verdict counts after the failed items' error.
    let verdict = match job.job_report(&done).filter(|_| result.is_ok()) {
        None => Ok(()),
        Some(r) => super::write_report(&r.map_err(anyhow::Error::msg)?, &job.job_report_path(), ctx.quiet),
    };
    drop(lock);
    result?;
    if !log.failed.is_empty() {
        let names: Vec<&str> = log.failed.iter().map(|f| f.sequence.as_str()).collect();
        anyhow::bail!(
            "{} of {} items failed: {} (the others completed)",
            names.len(),
            job.items().len(),
            names.join(", ")
        );
    }
    verdict
}
