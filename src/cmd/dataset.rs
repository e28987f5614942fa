//! `drape dataset simulate`: simulate many sequences into a training data set (layout and frame format:
//! `drape_sim::dataset`).

use std::path::PathBuf;
use std::sync::Arc;

use drape_stages::body::default_body::load_body;
use drape_stages::sim::SequenceConfig;
use drape_stages::simulate::{self, DatasetJob, DatasetMode, GarmentSpec, ItemOutcome};

use super::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: DatasetCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum DatasetCommand {
    /// Simulate every motion × garment × fabric into DIR (index.json, garments/, items/ID.pc2); resumable:
    /// items already complete and valid are skipped.
    Simulate(SimulateArgs),
    /// Build the training set from a simulated data set: every frame unposed into canonical space and
    /// encoded as the pyramid's UV images (DIR/index.json, garments/, items/); resumable.
    Build(BuildArgs),
}

#[derive(clap::Args, Debug)]
pub struct BuildArgs {
    /// The simulated data set (`drape dataset simulate --out`).
    #[arg(long)]
    pub sim: PathBuf,
    /// Output training set folder.
    #[arg(long)]
    pub out: PathBuf,
    /// The model config whose atlas resolution the images are made at: small, paper or a JSON file.
    #[arg(long, default_value = "small")]
    pub config: String,
    /// Motions held out for validation (file stems, comma-separated; a `STEM_mirror` goes with its
    /// original): never trained on.
    #[arg(long, value_delimiter = ',', default_value = "humanoid3d_walk,humanoid3d_punch")]
    pub val: Vec<String>,
    /// Items built in parallel; default the number of cores.
    #[arg(long)]
    pub jobs: Option<usize>,
}

#[derive(clap::Args, Debug)]
pub struct SimulateArgs {
    /// A folder of motion files (every .txt, .npz, .bvh, .glb, .gltf, .mat in it), or one motion file.
    #[arg(long)]
    pub motions: PathBuf,
    /// Garments, comma-separated: built-in kinds or garment .obj files.
    #[arg(long, value_delimiter = ',', required = true)]
    pub garments: Vec<String>,
    /// Output data set folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Fabrics, comma-separated (cotton, denim, silk, leather).
    #[arg(long, value_delimiter = ',', default_value = "cotton")]
    pub fabric: Vec<String>,
    /// Items simulated in parallel; default the number of cores.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Body model (.dbody or SMPL .npz); default the embedded MakeHuman body.
    #[arg(long)]
    pub body: Option<PathBuf>,
    /// A farm's first step: write only the garment templates (garments/).
    #[arg(long, conflicts_with_all = ["item", "index_only"])]
    pub garments_only: bool,
    /// A farm task: simulate only this item (MOTION__GARMENT__FABRIC); no index.
    #[arg(long, conflicts_with = "index_only")]
    pub item: Option<String>,
    /// A farm's last step: write only the index, of the items complete; fails if one is not.
    #[arg(long)]
    pub index_only: bool,
}

pub fn run(args: Args, ctx: &Ctx) -> anyhow::Result<()> {
    match args.command {
        DatasetCommand::Simulate(a) => simulate_cmd(a, ctx),
        DatasetCommand::Build(a) => build_cmd(a, ctx),
    }
}

fn simulate_cmd(a: SimulateArgs, ctx: &Ctx) -> anyhow::Result<()> {
    let motions = simulate::motion_files(&a.motions)?;
    let garments = a
        .garments
        .iter()
        .map(|g| GarmentSpec::parse(g))
        .collect::<Result<Vec<_>, _>>()?;
    let model = Arc::new(load_body(a.body.as_deref())?);
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    anyhow::ensure!(jobs >= 1, "--jobs must be at least 1");
    let items = motions.len() * garments.len() * a.fabric.len();
    if !ctx.quiet {
        eprintln!(
            "dataset: {} motions × {} garments × {} fabrics = {items} items, {jobs} at a time",
            motions.len(),
            garments.len(),
            a.fabric.len()
        );
    }
    let done = std::sync::atomic::AtomicUsize::new(0);
    let quiet = ctx.quiet;
    let report = simulate::run_dataset(
        DatasetJob {
            body_name: a
                .body
                .as_ref()
                .map_or_else(|| model.name.clone(), |p| p.display().to_string()),
            model,
            motions,
            garments,
            fabrics: a.fabric.clone(),
            out: a.out.clone(),
            jobs,
            config: SequenceConfig::default(),
            mode: match (&a.item, a.garments_only, a.index_only) {
                (Some(id), ..) => DatasetMode::Item(id.clone()),
                (None, true, _) => DatasetMode::Garments,
                (None, _, true) => DatasetMode::Index,
                _ => DatasetMode::All,
            },
        },
        &ctx.cancel,
        |o| {
            let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            // --quiet still prints errors, and a failed item is one.
            if quiet && !matches!(o, ItemOutcome::Failed(_)) {
                return;
            }
            match o {
                ItemOutcome::Done(r) => eprintln!(
                    "[{k}/{items}] {}: {} frames, inside {:.3}% (worst {:.3}%), strain {:.2}% mean {:.1}% max \
                     (glued to the skin: {:.2}%)",
                    r.id,
                    r.frames,
                    r.quality.mean_inside_percent,
                    r.quality.max_inside_percent,
                    r.quality.mean_strain * 100.0,
                    r.quality.max_strain * 100.0,
                    r.quality.mean_glued_strain * 100.0
                ),
                ItemOutcome::Skipped(r) => eprintln!("[{k}/{items}] {}: complete, skipped", r.id),
                ItemOutcome::Failed(f) => eprintln!("[{k}/{items}] {}: FAILED: {}", f.id, f.error),
            }
        },
    )?;
    let failed = report.failed();
    if !ctx.quiet {
        println!(
            "wrote {} ({} items complete, {failed} failed)",
            report.index.display(),
            report.outcomes.len() - failed
        );
    }
    if let Some(first) = report.outcomes.iter().find_map(|o| match o {
        ItemOutcome::Failed(f) => Some(f),
        _ => None,
    }) {
        anyhow::bail!(
            "{failed} of {items} items failed, the first {}: {} (all listed under `failed` in {})",
            first.id,
            first.error,
            report.index.display()
        );
    }
    Ok(())
}

fn build_cmd(a: BuildArgs, ctx: &Ctx) -> anyhow::Result<()> {
    use drape_stages::training_set::{self, BuildJob, BuildOutcome, Split};
    let config = drape_stages::model::PyramidConfig::named_or_file(&a.config)?;
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    anyhow::ensure!(jobs >= 1, "--jobs must be at least 1");
    let started = std::time::Instant::now();
    let quiet = ctx.quiet;
    let index = training_set::build(
        &BuildJob {
            sim: a.sim.clone(),
            out: a.out.clone(),
            atlas: config.atlas,
            val_motions: a.val.clone(),
            jobs,
        },
        &ctx.cancel,
        |o, k| {
            if quiet {
                return;
            }
            match o {
                BuildOutcome::Built(i) => eprintln!(
                    "[{k}] {} ({:?}): {} frames, unpose residual {:.4} mm, float16 error {:.4} mm",
                    i.id, i.split, i.frames, i.unpose_residual_mm, i.f16_error_mm
                ),
                BuildOutcome::Skipped(i) => eprintln!("[{k}] {}: complete, skipped", i.id),
            }
        },
    )
    .map_err(|e| match e {
        training_set::TrainingSetError::Cancelled => {
            eprintln!("dataset build: cancelled; the items built so far are kept, run again to resume");
            anyhow::Error::from(drape_stages::pipeline::PipelineError::Cancelled)
        }
        e => anyhow::Error::from(e),
    })?;
    let bytes: u64 = std::fs::read_dir(a.out.join("items"))
        .map(|rd| rd.flatten().filter_map(|e| e.metadata().ok()).map(|m| m.len()).sum())
        .unwrap_or(0);
    if !ctx.quiet {
        println!(
            "{}: {} items, {} training frames, {} validation frames (motions {}), {}x{} images, {:.1} MB, built in {:.1} s",
            a.out.display(),
            index.items.len(),
            index.frames(Split::Train),
            index.frames(Split::Val),
            index.val_motions.join(", "),
            index.atlas[0],
            index.atlas[1],
            bytes as f64 / 1e6,
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
