//! `drape train`'s loop: batches from the training set in a seeded order, Adam steps
//! (`drape_model::train`), a JSON log line per step, checkpoints every few minutes, at the end and
//! on cancel, a validation loss at every checkpoint (the sampling path, as users get it), the best
//! of them kept, and the loss curve as a PNG.
//!
//! ```text
//! OUT/checkpoint/   the latest state: pyramid (a `drape run --model` folder), optimiser, trainer.json
//! OUT/best/         the pyramid with the lowest validation loss so far
//! OUT/log.jsonl     one JSON object per step (losses, β, seconds) and per validation
//! OUT/loss.png      training and validation loss curves (log scale)
//! ```
//!
//! Resuming (`--resume`) reads OUT/checkpoint, cuts the log back to its step, and goes on: the data
//! order and the noise of a step depend on the seed and the step alone, and the optimiser's state is
//! restored, so the weights equal those of an uninterrupted run.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use std::time::{Duration, Instant};

use drape_model::burn::module::Module;
use drape_model::burn::prelude::{Device, Tensor, TensorData};
use drape_model::checkpoint::save_pyramid;
use drape_model::train::{BodyContact, StepLosses, TrainBatch, TrainConfig, Trainer};
use drape_model::{Conditions, Pyramid, PyramidConfig, SampleOptions, loss::masked_l2};
use drape_pipeline::CancelToken;
use serde::{Deserialize, Serialize};

use crate::error::PathIo;
use crate::training_set::{FlatBatch, Split, TrainingSet, step_picks};

pub struct TrainJob {
    pub data: PathBuf,
    pub out: PathBuf,
    pub pyramid: PyramidConfig,
    pub config: TrainConfig,
    /// Total steps of the run (a resumed run goes on to the same total).
    pub steps: usize,
    pub resume: bool,
    pub checkpoint_every: Duration,
    /// Validation frames per check (a fixed, evenly spaced subset of the validation split).
    pub val_frames: usize,
    /// The autodiff device training runs on.
    pub device: Device,
    /// Start from these weights instead of a fresh initialisation (ignored on resume).
    pub init: Option<Pyramid>,
}

/// A log line.
#[derive(Serialize, Deserialize, Clone, Debug)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum LogLine {
    Step {
        step: usize,
        seconds: f64,
        #[serde(flatten)]
        losses: StepLosses,
    },
    Val {
        step: usize,
        /// Masked L2 of the sampling path's UV image against the target (m²), and its root in mm.
        l2: f64,
        rms_mm: f64,
        /// The same for an all-zero offset image: the skinned template (offset models only).
        #[serde(default)]
        baseline_rms_mm: Option<f64>,
        /// Share of the garment's pixels inside the body (behind their contact planes, %), and the
        /// skinned template's (what the collision term acts on).
        #[serde(default)]
        inside_pct: Option<f64>,
        #[serde(default)]
        baseline_inside_pct: Option<f64>,
    },
}

impl LogLine {
    fn step(&self) -> usize {
        match self {
            LogLine::Step { step, .. } | LogLine::Val { step, .. } => *step,
        }
    }
}

/// Progress of the run, for the progress bar.
pub struct Progress<'a> {
    pub step: usize,
    pub steps: usize,
    pub losses: &'a StepLosses,
    /// Training frames per second over this session's steps.
    pub samples_per_second: f64,
    /// The last validation RMS (mm), if one ran, and the skinned template's on the same frames.
    pub val_rms_mm: Option<f64>,
    pub baseline_rms_mm: Option<f64>,
}

pub struct TrainSummary {
    pub steps: usize,
    pub best_val_rms_mm: Option<f64>,
    pub seconds: f64,
    pub cancelled: bool,
}

/// Why a training run could not start, go on or save.
#[derive(Debug, thiserror::Error)]
pub enum TrainRunError {
    #[error(transparent)]
    Io(#[from] PathIo),
    #[error(transparent)]
    Data(#[from] crate::training_set::TrainingSetError),
    #[error(transparent)]
    Model(#[from] drape_model::ModelError),
    #[error(transparent)]
    Write(#[from] drape_formats::atomic::WriteError),
    #[error("{}: line {line}: {source}", path.display())]
    Log {
        path: PathBuf,
        line: usize,
        #[source]
        source: serde_json::Error,
    },
    #[error("loss curve: {0}")]
    Curve(#[from] drape_formats::preview::SheetError),
    #[error(
        "model config {config}: atlas {model:?}, but the training set {} was built at {data:?} (rebuild it with --config {config})",
        set.display()
    )]
    Atlas {
        config: String,
        model: [usize; 2],
        set: PathBuf,
        data: [usize; 2],
    },
    #[error(
        "{}: the training set has no motion cues, which model {config} reads (run `drape dataset build` on it again: it adds only the cues)",
        set.display()
    )]
    NoCues { config: String, set: PathBuf },
    #[error("{}: a run is there already; --resume to go on with it, or choose another --out", checkpoint.display())]
    RunExists { checkpoint: PathBuf },
}

/// A batch of flat arrays as tensors on `device`.
pub fn tensors(b: &FlatBatch, device: &Device) -> TrainBatch {
    let [h, w] = b.hw;
    let t = |v: &[f32], c: usize| Tensor::<4>::from_data(TensorData::new(v.to_vec(), [b.batch, c, h, w]), device);
    TrainBatch {
        target: t(&b.target, 3),
        template: t(&b.template, 3),
        body: t(&b.body, 3),
        normals: t(&b.normals, 3),
        mask: t(&b.mask, 1),
        contact: Some(BodyContact {
            point: t(&b.contact_point, 3),
            normal: t(&b.contact_normal, 3),
        }),
        motion: (!b.motion.is_empty()).then(|| {
            let cues = b.motion.len() / b.batch;
            Tensor::<2>::from_data(TensorData::new(b.motion.clone(), [b.batch, cues]), device)
        }),
    }
}

/// The validation loss: the sampling path (VAE_norm's normals, prior latents of seed 0), as `drape
/// run` drapes, against the target; on the plain (inference) device.
pub fn validation_l2(
    model: &Pyramid,
    config: &PyramidConfig,
    val: &TrainingSet,
    picks: &[usize],
    device: &Device,
) -> f64 {
    validation_pass(Some(model), config, val, picks, device).l2
}

/// What a validation pass measures.
#[derive(Clone, Copy, Debug)]
pub struct ValScore {
    /// Masked L2 against the target (m²).
    pub l2: f64,
    /// Share of the masked pixels whose garment point lies behind its body contact plane (inside
    /// the posed body), in %.
    pub inside_pct: f64,
}

/// The model's sampling path (or, with no model, an all-zero image) on `picks`.
pub fn validation_pass(
    model: Option<&Pyramid>,
    config: &PyramidConfig,
    val: &TrainingSet,
    picks: &[usize],
    device: &Device,
) -> ValScore {
    let mut sum = 0.0;
    let (mut inside, mut pixels) = (0.0, 0.0);
    let chunk = 4;
    for p in picks.chunks(chunk) {
        let b = tensors(&val.batch(p), device);
        let uv = match model {
            Some(model) => {
                let conds = Conditions {
                    motion: b.motion.clone(),
                    ..Conditions::new(config, b.template.clone(), b.body.clone(), b.mask.clone())
                };
                model
                    .sample(&conds, SampleOptions::seed(0))
                    .expect("validated shapes")
                    .uv
            }
            None => b.target.zeros_like(),
        };
        let garment = config.target.garment(uv.clone(), b.template.clone()); // [B, 3, H, W] canonical m
        if let Some(c) = &b.contact {
            let (gap, reach) = drape_model::loss::contact_gap(garment, c.point.clone(), c.normal.clone()); // [B, 1, H, W]
            let behind = gap.lower_elem(0.0).float() * reach * b.mask.clone();
            inside += behind.sum().into_scalar::<f32>() as f64;
            pixels += b.mask.clone().sum().into_scalar::<f32>() as f64;
        }
        let l = masked_l2(uv, b.target, b.mask).into_scalar::<f32>() as f64;
        sum += l * p.len() as f64;
    }
    ValScore {
        l2: sum / picks.len().max(1) as f64,
        inside_pct: 100.0 * inside / pixels.max(1.0),
    }
}

fn read_log(path: &Path, before: usize) -> Result<Vec<LogLine>, TrainRunError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(PathIo::at(path)(e).into()),
    };
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let l: LogLine = serde_json::from_str(line).map_err(|source| TrainRunError::Log {
            path: path.to_path_buf(),
            line: n + 1,
            source,
        })?;
        if l.step() < before {
            out.push(l);
        }
    }
    Ok(out)
}

fn write_log(path: &Path, lines: &[LogLine]) -> Result<(), TrainRunError> {
    let mut text = String::new();
    for l in lines {
        text.push_str(&serde_json::to_string(l).expect("log serialises"));
        text.push('\n');
    }
    Ok(drape_formats::atomic::write_bytes(path, text.as_bytes())?)
}

/// Draws the last level's training loss (mean per 20 steps) and the validation loss on a log scale.
pub fn loss_curve(lines: &[LogLine], path: &Path) -> Result<(), TrainRunError> {
    use drape_formats::preview::{ContactSheet, Image};
    use glam::Vec2;
    let (w, h) = (800usize, 400usize);
    let mut img = Image::new(w, h, [255, 255, 255]);
    let train: Vec<(usize, f64)> = lines
        .iter()
        .filter_map(|l| match l {
            LogLine::Step { step, losses, .. } => Some((*step, losses.reconstruction())),
            _ => None,
        })
        .collect();
    let val: Vec<(usize, f64)> = lines
        .iter()
        .filter_map(|l| match l {
            LogLine::Val { step, l2, .. } => Some((*step, *l2)),
            _ => None,
        })
        .collect();
    let smooth: Vec<(usize, f64)> = train
        .chunks(20)
        .map(|c| (c[c.len() / 2].0, c.iter().map(|x| x.1).sum::<f64>() / c.len() as f64))
        .collect();
    let all: Vec<f64> = smooth.iter().chain(&val).map(|x| x.1).filter(|v| *v > 0.0).collect();
    if all.is_empty() {
        return Ok(());
    }
    let (lo, hi) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
        (a.min(v.log10()), b.max(v.log10()))
    });
    let (lo, hi) = (lo.floor(), hi.ceil().max(lo.floor() + 1.0));
    let last = train
        .last()
        .map_or(1, |x| x.0)
        .max(val.last().map_or(1, |x| x.0))
        .max(1);
    let (mx, my) = (40.0f32, 20.0f32);
    let px = |s: usize, v: f64| {
        Vec2::new(
            mx + (w as f32 - 2.0 * mx) * s as f32 / last as f32,
            my + (h as f32 - 2.0 * my) * ((hi - v.max(1e-30).log10()) / (hi - lo)) as f32,
        )
    };
    // Decade grid lines.
    let mut d = lo;
    while d <= hi {
        let y = px(0, 10f64.powf(d)).y;
        img.line(Vec2::new(mx, y), Vec2::new(w as f32 - mx, y), [220, 220, 220]);
        d += 1.0;
    }
    img.line(Vec2::new(mx, my), Vec2::new(mx, h as f32 - my), [0, 0, 0]);
    img.line(
        Vec2::new(mx, h as f32 - my),
        Vec2::new(w as f32 - mx, h as f32 - my),
        [0, 0, 0],
    );
    for pair in smooth.windows(2) {
        img.line(px(pair[0].0, pair[0].1), px(pair[1].0, pair[1].1), [30, 90, 200]);
    }
    for pair in val.windows(2) {
        img.line(px(pair[0].0, pair[0].1), px(pair[1].0, pair[1].1), [220, 60, 30]);
    }
    for &(s, v) in &val {
        let p = px(s, v);
        for dy in -2..=2 {
            img.line(
                p + Vec2::new(-2.0, dy as f32),
                p + Vec2::new(2.0, dy as f32),
                [220, 60, 30],
            );
        }
    }
    let mut sheet = ContactSheet::new(w, h, 1);
    sheet.push(img)?;
    // Atomic: a reader (a browser refreshing the curve mid-run) never sees half a PNG.
    Ok(sheet.write_png(path)?)
}

/// Runs (or resumes) a training run; `on_step` sees every step's progress.
pub fn train(
    job: TrainJob,
    cancel: &CancelToken,
    mut on_step: impl FnMut(&Progress),
) -> Result<TrainSummary, TrainRunError> {
    let started = Instant::now();
    let (skip, garments) = (&job.config.skip_motions, &job.config.garments);
    let train_set = TrainingSet::open_subset(&job.data, Split::Train, skip, garments)?;
    // Validation on the same garments (a model of bottoms is judged on bottoms).
    let val_set = TrainingSet::open_subset(&job.data, Split::Val, &[], garments).ok();
    let mut pyramid = job.pyramid.clone();
    // The data decides what the UV image holds; the config's architecture is the user's.
    pyramid.target = train_set.index.target;
    if pyramid.atlas != train_set.index.atlas {
        return Err(TrainRunError::Atlas {
            config: pyramid.name.clone(),
            model: pyramid.atlas,
            set: job.data.clone(),
            data: train_set.index.atlas,
        });
    }
    let val_lacks = val_set.as_ref().is_some_and(|v| !v.has_cues);
    if pyramid.motion.is_some() && (!train_set.has_cues || val_lacks) {
        return Err(TrainRunError::NoCues {
            config: pyramid.name.clone(),
            set: job.data.clone(),
        });
    }
    std::fs::create_dir_all(&job.out).map_err(PathIo::at(&job.out))?;
    let ckpt = job.out.join("checkpoint");
    let best = job.out.join("best");
    let log_path = job.out.join("log.jsonl");
    let mut trainer = if job.resume {
        Trainer::resume(&ckpt, &pyramid, &job.config, &job.device)?
    } else {
        if ckpt.exists() {
            return Err(TrainRunError::RunExists { checkpoint: ckpt });
        }
        match job.init {
            Some(m) => Trainer::from_model(m, pyramid.clone(), job.config.clone()),
            None => Trainer::new(pyramid.clone(), job.config.clone(), &job.device),
        }
    };
    let mut log = read_log(&log_path, trainer.state.step)?;
    write_log(&log_path, &log)?;
    let mut best_val = log
        .iter()
        .filter_map(|l| match l {
            LogLine::Val { l2, .. } => Some(*l2),
            _ => None,
        })
        .fold(None, |b: Option<f64>, v| Some(b.map_or(v, |b| b.min(v))));
    let val_picks: Vec<usize> = val_set.as_ref().map_or_else(Vec::new, |v| {
        let n = job.val_frames.min(v.len()).max(1);
        (0..n).map(|i| i * v.len() / n).collect()
    });
    let inference = Device::flex();
    let baseline = match (&val_set, pyramid.target) {
        (Some(v), drape_model::config::UvTarget::TemplateOffset) => {
            Some(validation_pass(None, &pyramid, v, &val_picks, &inference))
        }
        _ => None,
    };
    let baseline_rms_mm = baseline.map(|b| b.l2.max(0.0).sqrt() * 1000.0);
    let baseline_inside_pct = baseline.map(|b| b.inside_pct);
    let mut last_val: Option<f64> = best_val.map(|v| v.sqrt() * 1000.0);
    let mut append = std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(&log_path)
        .map_err(PathIo::at(&log_path))?;
    let mut checkpoint =
        |trainer: &Trainer, log: &mut Vec<LogLine>, append: &mut std::fs::File| -> Result<Option<f64>, TrainRunError> {
            let step = trainer.state.step;
            let mut val_rms = None;
            if let Some(v) = &val_set {
                let model = trainer.model.valid().to_device(&inference);
                let score = validation_pass(Some(&model), &trainer.pyramid, v, &val_picks, &inference);
                let l2 = score.l2;
                let rms_mm = l2.max(0.0).sqrt() * 1000.0;
                let line = LogLine::Val {
                    step,
                    l2,
                    rms_mm,
                    baseline_rms_mm,
                    inside_pct: Some(score.inside_pct),
                    baseline_inside_pct,
                };
                writeln!(append, "{}", serde_json::to_string(&line).expect("log serialises"))
                    .map_err(PathIo::at(&log_path))?;
                log.push(line);
                if best_val.is_none_or(|b| l2 < b) {
                    best_val = Some(l2);
                    // A kill mid-save leaves the previous best whole.
                    let tmp = drape_formats::atomic::AtomicDir::create(&best)?;
                    save_pyramid(&model, &trainer.pyramid, tmp.path())?;
                    tmp.commit()?;
                }
                val_rms = Some(rms_mm);
            }
            trainer.save(&ckpt)?;
            loss_curve(log, &job.out.join("loss.png"))?;
            Ok(val_rms)
        };
    let first_step = trainer.state.step;
    let session = Instant::now();
    let mut last_ckpt = Instant::now();
    let mut cancelled = false;
    while trainer.state.step < job.steps {
        if cancel.is_cancelled() {
            cancelled = true;
            break;
        }
        let step = trainer.state.step;
        let picks = step_picks(train_set.len(), job.config.batch, job.config.seed, step);
        let batch = tensors(&train_set.batch(&picks), &job.device);
        let t = Instant::now();
        let losses = trainer.step(&batch)?;
        let line = LogLine::Step {
            step,
            seconds: t.elapsed().as_secs_f64(),
            losses: losses.clone(),
        };
        writeln!(append, "{}", serde_json::to_string(&line).expect("log serialises")).map_err(PathIo::at(&log_path))?;
        log.push(line);
        let done = trainer.state.step - first_step;
        on_step(&Progress {
            step: trainer.state.step,
            steps: job.steps,
            losses: &losses,
            samples_per_second: (done * job.config.batch) as f64 / session.elapsed().as_secs_f64().max(1e-9),
            val_rms_mm: last_val,
            baseline_rms_mm,
        });
        if last_ckpt.elapsed() >= job.checkpoint_every && trainer.state.step < job.steps {
            if let Some(v) = checkpoint(&trainer, &mut log, &mut append)? {
                last_val = Some(v);
            }
            last_ckpt = Instant::now();
        }
    }
    if trainer.state.step > first_step || !ckpt.exists() {
        checkpoint(&trainer, &mut log, &mut append)?;
    }
    Ok(TrainSummary {
        steps: trainer.state.step,
        best_val_rms_mm: best_val.map(|v| v.max(0.0).sqrt() * 1000.0),
        seconds: started.elapsed().as_secs_f64(),
        cancelled,
    })
}
