//! `drape farm openjd JOB.toml --out BUNDLE/`: a batch job as an Open Job Description job bundle for
//! AWS Deadline Cloud (`deadline bundle submit BUNDLE/`) or a local `openjd run BUNDLE/template.yaml`.
//! The layout and the steps are documented in drape_stages::farm::openjd; the tasks run `drape chunk`
//! and `drape stitch`.

use std::path::PathBuf;

use drape_stages::farm::FarmJob;
use drape_stages::farm::openjd::{BundleOptions, MAX_TASKS_PER_STEP, write_drape_bundle};

use super::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: FarmCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum FarmCommand {
    /// Write an OpenJD job bundle (template.yaml, parameter_values.yaml, asset_references.yaml) that
    /// drapes the job's items in frame chunks (one task each), stitches every item and summarises; or,
    /// for a `[simulate]` job file, simulates a data set with one task per item.
    Openjd(OpenjdArgs),
}

#[derive(clap::Args, Debug)]
pub struct OpenjdArgs {
    /// The job file: a `drape batch` job (samples/jobs/example.toml) or a `[simulate]` data-set job
    /// (samples/jobs/simulate.toml).
    pub job: PathBuf,
    /// The bundle folder to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Frames per drape task (and per USD value clip); default the job's `clip_frames`, else 100.
    #[arg(long)]
    pub chunk_frames: Option<usize>,
    /// The drape command the workers run (the bundle's DrapeCommand parameter); default this
    /// executable's absolute path, right for a local `openjd run` and a farm sharing this install.
    #[arg(long)]
    pub drape_command: Option<String>,
    /// Tasks per drape step (OpenJD allows at most 1024 values per task parameter; more tasks make
    /// more steps).
    #[arg(long, default_value_t = MAX_TASKS_PER_STEP)]
    pub max_tasks_per_step: usize,
}

pub fn run(a: Args, ctx: &Ctx) -> anyhow::Result<()> {
    let FarmCommand::Openjd(a) = a.command;
    let drape_command = match &a.drape_command {
        Some(c) => c.clone(),
        None => std::env::current_exe()?.display().to_string(),
    };
    let options = BundleOptions {
        drape_command,
        max_tasks_per_step: a.max_tasks_per_step,
    };
    let bundle = if drape_stages::farm::simulate::is_simulate_job(&a.job)? {
        let job = drape_stages::farm::simulate::SimulateJobFile::read(&a.job)?;
        drape_stages::farm::simulate::write_simulate_bundle(&job, &a.out, &options)?
    } else {
        let farm = FarmJob::read(&a.job, None, a.chunk_frames)?;
        write_drape_bundle(&farm, &a.out, &options)?
    };
    if !ctx.quiet {
        println!(
            "{}: {} tasks in {} steps\n  check:  openjd check {}\n  run it here:  {}\n  submit:  deadline bundle submit {}",
            bundle.dir.display(),
            bundle.tasks,
            bundle.steps,
            bundle.files[0].display(),
            bundle.local_run(),
            bundle.dir.display()
        );
    }
    Ok(())
}
