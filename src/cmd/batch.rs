//! `drape batch JOB.toml`: many motions × garments × samples through one graph, resumable. The job file
//! format is documented in drape_stages::batch and shown in samples/jobs/example.toml.

use std::path::PathBuf;
use std::sync::Arc;

use drape_stages::batch::{Job, OutLock};
use drape_stages::body::default_body::load_body;
use drape_stages::drape::{self, GraphOptions};
use drape_stages::garment::BodyAssets;
use drape_stages::pyramids::choose_models;
use drape_stages::sequence::{RunOptions, SequenceSpec};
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
    let s = &job.spec;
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
    for item in &job.items {
        match (a.force, job.check_complete(item)) {
            (false, Ok(m)) => skipped.push(m),
            (_, _) => todo.push(item.clone()),
        }
    }
    if !ctx.quiet {
        println!(
            "{}: {} items, {} complete from an earlier run, {} to drape",
            a.job.display(),
            job.items.len(),
            skipped.len(),
            todo.len()
        );
    }
    let (models, warning) =
        choose_models(s.baseline, s.model.as_deref(), &s.device, false).map_err(anyhow::Error::msg)?;
    if let (Some(w), false) = (warning, ctx.quiet) {
        eprintln!("warning: {w}");
    }
    let body = load_body(s.body.as_deref())?;
    body.check_betas(&s.betas)
        .map_err(|e| anyhow::anyhow!("{}: betas: {e}", a.job.display()))?;
    let opts = RunOptions {
        assets: Arc::new(BodyAssets::new(body)),
        betas: s.betas.clone(),
        model: models,
        levels: s.levels,
        with_body: s.with_body,
        clean_temporaries: true,
    };
    anyhow::ensure!(
        s.clip_frames != Some(0),
        "{}: clip_frames must be at least 1",
        a.job.display()
    );
    let graph_opts = GraphOptions {
        clip_frames: s.clip_frames,
        preview_frames: s.preview_frames,
        push_out: s.push_out.then_some(s.push_out_mm * 1e-3),
        recount_inside: s.report.is_some(),
        ..GraphOptions::default()
    };
    let by_name: std::collections::HashMap<String, SequenceSpec> =
        todo.iter().map(|i| (i.name.clone(), i.clone())).collect();
    let manifest_job = job.clone();
    let on_complete: drape::OnComplete = Box::new(move |seq, done| {
        let item = by_name
            .get(seq.name())
            .ok_or_else(|| format!("unknown item {}", seq.name()))?;
        manifest_job.complete_item(item, done)
    });
    let run = drape::build(todo.clone(), opts, &graph_opts, Some(on_complete))?;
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
            job.items.len(),
            names.join(", ")
        );
    }
    verdict
}
