//! `drape stitch JOB.toml --chunk-frames N [--item ITEM | --summary]`: a farm job's last steps.
//! `--item` assembles one item from its chunks (checks in drape_stages::farm::stitch); with neither
//! flag every item not complete yet is stitched, then the summary is written; `--summary` writes only
//! the summary (`OUT/summary.json`, and `OUT/report.json` with `[report]`) and fails when an item is not
//! complete. Idempotent: a stitched item is left as it is.

use std::path::PathBuf;

use drape_stages::farm::FarmJob;
use drape_stages::farm::stitch::{Stitched, run_options, stitch_item};
use drape_stages::sinks::CompletedSequence;
use drape_stages::summary;

use super::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The batch job file (TOML).
    pub job: PathBuf,
    /// Frames per chunk: the --chunk-frames of the job's tasks (default the job's `clip_frames`, else 100).
    #[arg(long)]
    pub chunk_frames: Option<usize>,
    /// The output folder, instead of the job file's `out`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Stitch only this item (no summary).
    #[arg(long, conflicts_with = "summary")]
    pub item: Option<String>,
    /// Stitch nothing: write the summary of the items stitched already.
    #[arg(long)]
    pub summary: bool,
}

pub fn run(a: Args, ctx: &Ctx) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let farm = FarmJob::read(&a.job, a.out.as_deref(), a.chunk_frames)?;
    let items = match (&a.item, a.summary) {
        (Some(name), _) => vec![farm.item(name)?.clone()],
        (None, true) => Vec::new(),
        (None, false) => farm.job.items().to_vec(),
    };
    let opts = if items.is_empty() {
        None
    } else {
        Some(run_options(&farm)?)
    };
    let mut now: Vec<CompletedSequence> = Vec::new();
    let mut failed = Vec::new();
    for item in &items {
        if ctx.cancel.is_cancelled() {
            anyhow::bail!(drape_stages::pipeline::PipelineError::Cancelled);
        }
        let t0 = std::time::Instant::now();
        match stitch_item(&farm, item, opts.as_ref().expect("options for items")) {
            Ok(Stitched::Now(done)) => {
                if !ctx.quiet {
                    let frames = done.metrics.as_ref().map_or(0, |m| m.frames);
                    println!(
                        "{}: stitched {frames} frames, {} files, in {:.0} ms",
                        item.name,
                        done.files.len(),
                        t0.elapsed().as_secs_f64() * 1e3
                    );
                }
                now.push(done);
            }
            Ok(Stitched::Already(_)) => {
                if !ctx.quiet {
                    println!("{}: complete from an earlier stitch, nothing to do", item.name);
                }
            }
            Err(e) => {
                eprintln!("error: {e}");
                failed.push(item.name.clone());
            }
        }
    }
    if a.item.is_some() {
        anyhow::ensure!(failed.is_empty(), "{}: not stitched", failed.join(", "));
        return Ok(());
    }
    let summary = farm.summary(&now);
    drape_stages::sim::dataset::write_json_atomic(&farm.summary_path(), &summary)?;
    if !ctx.quiet {
        let rows: Vec<CompletedSequence> = summary
            .items
            .iter()
            .filter(|i| i.metrics.is_some())
            .map(|i| CompletedSequence {
                id: 0,
                name: i.item.clone(),
                files: Vec::new(),
                metrics: i.metrics.clone(),
            })
            .collect();
        print!("{}", summary::table(&rows));
        for i in summary.items.iter().filter(|i| i.metrics.is_none()) {
            println!("{:<32} {}", i.item, i.status);
        }
        println!(
            "wrote {} ({} items, {} incomplete) in {:.0} ms",
            farm.summary_path().display(),
            summary.items.len(),
            summary.incomplete.len(),
            started.elapsed().as_secs_f64() * 1e3
        );
    }
    anyhow::ensure!(
        summary.incomplete.is_empty(),
        "{} of {} items are not complete: {} (see {})",
        summary.incomplete.len(),
        summary.items.len(),
        summary.incomplete.join(", "),
        farm.summary_path().display()
    );
    match farm.job.job_report(&now) {
        None => Ok(()),
        Some(r) => super::write_report(&r.map_err(anyhow::Error::msg)?, &farm.job.job_report_path(), ctx.quiet),
    }
}
