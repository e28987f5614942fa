//! `drape train`: train the pyramid on a training set (`drape dataset build`).

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Duration;

use drape_stages::model::PyramidConfig;
use drape_stages::model::burn::prelude::Device;
use drape_stages::model::train::TrainConfig;
use drape_stages::train_run::{self, TrainJob};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Model config: small, paper or a JSON file.
    #[arg(long, default_value = "small")]
    pub config: String,
    /// The training set (`drape dataset build --out`).
    #[arg(long)]
    pub data: PathBuf,
    /// Output folder: checkpoint/, best/, log.jsonl, loss.png.
    #[arg(long)]
    pub out: PathBuf,
    /// Total Adam steps.
    #[arg(long, default_value_t = 4000)]
    pub steps: usize,
    /// Go on with the run in --out (same settings) to --steps.
    #[arg(long)]
    pub resume: bool,
    /// Start from the weights of this checkpoint (a fresh optimiser; not with --resume): the same
    /// architecture as --config, its first levels (the finer ones start fresh), or levels whose
    /// decoders --config gives more blocks per stage (the new blocks start near the identity).
    #[arg(long, conflicts_with = "resume")]
    pub init: Option<PathBuf>,
    /// Minutes between checkpoints (also written at the end and on Ctrl-C).
    #[arg(long, default_value_t = 5.0)]
    pub checkpoint_minutes: f64,
    /// Adam's learning rate.
    #[arg(long, default_value_t = 1e-4)]
    pub lr: f64,
    /// Decay the learning rate linearly to this by the last step (default: constant).
    #[arg(long)]
    pub lr_end: Option<f64>,
    /// Frames per step.
    #[arg(long, default_value_t = 4)]
    pub batch: usize,
    /// KL weight at the start and its ceiling once the reconstruction loss is flat.
    #[arg(long, default_value_t = 1e-4)]
    pub beta_start: f64,
    #[arg(long, default_value_t = 1e-3)]
    pub beta_max: f64,
    /// Seed of the data order and the noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Validation frames scored at each checkpoint.
    #[arg(long, default_value_t = 32)]
    pub val_frames: usize,
    /// Adam's ε (PyTorch's 1e-8 by default; burn's own default is 1e-5, too large for losses in m²).
    #[arg(long, default_value_t = 1e-8)]
    pub adam_epsilon: f64,
    /// Weight of the body collision term (the paper's: garment points whose posed gap to the body,
    /// along the normal of the body's tangent plane nearest the simulated cloth, is below
    /// --collision-mm cost the squared shortfall in m²); 0 leaves it out.
    #[arg(long, default_value_t = 0.0)]
    pub collision: f64,
    /// The collision term's margin in mm (the paper's ε = 4 mm).
    #[arg(long, default_value_t = 4.0)]
    pub collision_mm: f64,
    /// Leave VAE_norm untrained (an ablation).
    #[arg(long)]
    pub no_vae_norm: bool,
    /// Leave these training motions out (comma-separated stems; a stem's `_mirror` goes with it),
    /// e.g. the floor motions for a model of standing ones.
    #[arg(long, value_delimiter = ',')]
    pub skip_motions: Vec<String>,
    /// Train (and validate) on these garments of the set only (comma-separated names).
    #[arg(long, value_delimiter = ',')]
    pub garments: Vec<String>,
    /// Train the pyramid of the config's first N levels (the paper's incremental phases: `--levels
    /// 1` fits level 0 alone, at a fraction of a whole step's cost, and its checkpoints drape with
    /// that level; a later run with `--init` and more levels adds the finer ones on the residual).
    /// Default: every level.
    #[arg(long)]
    pub levels: Option<usize>,
    /// Steps of a linear learning-rate warm-up from 0 (for fine-tuning with --init: Adam's first
    /// steps otherwise move every weight by about the rate).
    #[arg(long, default_value_t = 0)]
    pub warmup_steps: usize,
    /// How each level's prediction reaches the next resolution: the learned upscalers (the paper's),
    /// or the deterministic push-pull fill, which leaves them out of the model (half the sampling
    /// time; a level added on trained ones then starts exactly where they are).
    #[arg(long, value_enum, default_value_t = super::Upscale::Learned)]
    pub upscale: super::Upscale,
    /// Keep the first N levels, the condition encoders and VAE_norm as they are and train only the
    /// finer levels (the paper's incremental phases; with --init from an N-level model, e.g.
    /// `--levels 2 --freeze-levels 1`). A step then runs no backward pass through the frozen parts.
    #[arg(long, default_value_t = 0)]
    pub freeze_levels: usize,
    /// Keep the condition encoders and VAE_norm as they are and train every level (a fine-tune of
    /// a trained model's levels, with --init): no backward pass through the atlas-resolution
    /// encoders, the larger part of a one-level step.
    #[arg(long)]
    pub freeze_conditions: bool,
    /// Condition the decoders on the frame's motion cues (the root's effective gravity, spin and
    /// velocity now and up to 0.75 s ago: `drape_body::motion_cues`), beyond the paper's single
    /// frame; with --init from a model without them, the cue embedding starts at zero.
    #[arg(long)]
    pub motion_cues: bool,
}

pub fn run(a: Args, ctx: &Ctx) -> anyhow::Result<()> {
    anyhow::ensure!(a.steps >= 1, "--steps must be at least 1");
    anyhow::ensure!(a.batch >= 1, "--batch must be at least 1");
    anyhow::ensure!(a.levels != Some(0), "--levels must be at least 1");
    anyhow::ensure!(
        a.adam_epsilon > 0.0 && a.adam_epsilon.is_finite(),
        "--adam-epsilon must be a positive number"
    );
    anyhow::ensure!(a.lr > 0.0 && a.lr.is_finite(), "--lr must be a positive number");
    anyhow::ensure!(
        a.collision >= 0.0 && a.collision.is_finite(),
        "--collision must be 0 or a positive number"
    );
    anyhow::ensure!(
        a.collision_mm >= 0.0 && a.collision_mm.is_finite(),
        "--collision-mm must be 0 or a positive number of mm"
    );
    if let Some(e) = a.lr_end {
        anyhow::ensure!(e > 0.0 && e.is_finite(), "--lr-end must be a positive number");
    }
    anyhow::ensure!(
        a.checkpoint_minutes > 0.0 && a.checkpoint_minutes.is_finite(),
        "--checkpoint-minutes must be positive"
    );
    let mut pyramid = PyramidConfig::named_or_file(&a.config)?;
    if a.upscale == super::Upscale::Fill {
        for l in &mut pyramid.levels {
            l.upscaler = None;
        }
        pyramid.name = format!("{}-fill", pyramid.name);
    }
    if let Some(l) = a.levels {
        let n = pyramid.levels.len();
        anyhow::ensure!(l <= n, "--levels {l}: the {} config has {n} levels", a.config);
        // The first `l` levels are a pyramid of their own (level l − 1's upscaler brings its output
        // to the atlas), so checkpoints, resume, eval and `drape run --model` need nothing else.
        if l < n {
            pyramid.levels.truncate(l);
            pyramid.name = format!("{}-L{l}", pyramid.name);
        }
    }
    if a.motion_cues {
        pyramid.motion = Some(drape_stages::model::config::MotionConfig {
            cues: drape_stages::body::motion_cues::CUES,
            hidden: 64,
            version: drape_stages::body::motion_cues::CUES_VERSION,
        });
        pyramid.name = format!("{}-motion", pyramid.name);
    }
    let config = TrainConfig {
        lr: a.lr,
        lr_end: a.lr_end,
        decay_steps: if a.lr_end.is_some() { a.steps } else { 0 },
        warmup_steps: a.warmup_steps,
        batch: a.batch,
        beta_start: a.beta_start,
        beta_max: a.beta_max,
        seed: a.seed,
        vae_norm: !a.no_vae_norm,
        skip_motions: a.skip_motions.clone(),
        garments: a.garments.clone(),
        adam_epsilon: a.adam_epsilon,
        collision: a.collision,
        collision_eps: a.collision_mm * 1e-3,
        frozen_levels: a.freeze_levels,
        frozen_conditions: a.freeze_conditions,
        ..TrainConfig::default()
    };
    anyhow::ensure!(
        a.freeze_levels < pyramid.levels.len(),
        "--freeze-levels {}: the pyramid trained has {} level(s), so nothing would train",
        a.freeze_levels,
        pyramid.levels.len()
    );
    anyhow::ensure!(
        a.freeze_levels == 0 || a.init.is_some() || a.resume,
        "--freeze-levels {} keeps levels as they are: start from trained ones with --init",
        a.freeze_levels
    );
    // What the UV image holds is the data's (the run sets it too): known before an --init model is
    // built, so its fresh levels start as an offset model's do.
    pyramid.target = drape_stages::training_set::TrainingIndex::read(&a.data)?.target;
    let device = Device::flex().autodiff();
    let init = match &a.init {
        None => None,
        Some(dir) => {
            let (model, stored) = drape_stages::model::checkpoint::open_pyramid(dir, &device)?;
            // The same architecture, or its first levels (a later incremental phase: the finer
            // levels start fresh on the trained coarse ones).
            let model = drape_stages::model::train::extend_model(model, &stored, &pyramid, a.seed, &device);
            anyhow::ensure!(
                model.is_some(),
                "--init {}: its architecture ({}, {} levels) is neither --config {}'s, nor its first levels, nor those with shallower decoders",
                dir.display(),
                stored.name,
                stored.levels.len(),
                a.config
            );
            model
        }
    };
    let draw = !ctx.quiet && std::io::stderr().is_terminal();
    let bar = draw.then(|| {
        let bar = ProgressBar::with_draw_target(Some(a.steps as u64), ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template("train [{elapsed_precise}] {wide_bar} {pos}/{len} steps (eta {eta}) {msg}")
                .expect("static template")
                .progress_chars("=> "),
        );
        bar
    });
    let quiet = ctx.quiet;
    let mut last_print = std::time::Instant::now();
    let summary = train_run::train(
        TrainJob {
            data: a.data.clone(),
            out: a.out.clone(),
            pyramid,
            config,
            steps: a.steps,
            resume: a.resume,
            checkpoint_every: Duration::from_secs_f64(a.checkpoint_minutes * 60.0),
            val_frames: a.val_frames,
            device,
            init,
        },
        &ctx.cancel,
        |p| {
            let msg = format!(
                "loss {:.3e} (last level {:.3e} m², β {:.1e}), {:.2} samples/s{}",
                p.losses.total,
                p.losses.reconstruction(),
                p.losses.beta,
                p.samples_per_second,
                p.val_rms_mm
                    .map_or_else(String::new, |v| format!(", val {v:.2} mm RMS"))
            );
            if let Some(bar) = &bar {
                bar.set_position(p.step as u64);
                bar.set_message(msg);
            } else if !quiet && (last_print.elapsed().as_secs() >= 30 || p.step == p.steps) {
                // Not a terminal (a log file, a farm): one line every 30 s.
                eprintln!("train: step {}/{}: {msg}", p.step, p.steps);
                last_print = std::time::Instant::now();
            }
        },
    )
    .map_err(anyhow::Error::msg)?;
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    if !ctx.quiet {
        println!(
            "{}: {} steps in {:.0} s{}; checkpoint in {}/checkpoint, best in {}/best",
            a.out.display(),
            summary.steps,
            summary.seconds,
            summary
                .best_val_rms_mm
                .map_or_else(String::new, |v| format!(", best validation {v:.2} mm RMS (UV image)")),
            a.out.display(),
            a.out.display()
        );
    }
    if summary.cancelled {
        eprintln!(
            "train: cancelled at step {}; the checkpoint is saved: run again with --resume",
            summary.steps
        );
        return Err(drape_stages::pipeline::PipelineError::Cancelled.into());
    }
    Ok(())
}
