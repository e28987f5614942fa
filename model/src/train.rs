//! Training the pyramid (DESIGN.md §2, §3b): one Adam step of the whole model on a batch of UV images,
//! the β schedule of the KL terms, and checkpoints that resume to the same weights.
//!
//! What one step optimises (all image terms in m², over the pixels inside the garment mask):
//! - every level's accumulated prediction against the target at that level's resolution (the
//!   reconstruction path: each level's encoder sees the ground truth, later levels the residual);
//! - β · KL of every level's posterior against N(0, I);
//! - with a collision weight, that weight times the body collision term (`loss::collision`) of the
//!   atlas-resolution output, the garment against each pixel's body contact plane with the
//!   paper's margin ε;
//! - VAE_norm: its decoded normals against the ground-truth normals, plus β · KL. It reads the
//!   template and body code detached, so the normals' larger loss (unit vectors, not centimetre
//!   offsets) does not steer the condition encoders the levels share.
//!
//! Frozen parts (`frozen_conditions`, `frozen_levels`: the condition encoders and VAE_norm) are
//! constants of a step: on the flex CPU device they run on its inference device, with the fused
//! kernels, and only their outputs enter the graph (a `--freeze-conditions` one-level step at batch 8,
//! one thread: 16 samples/s through the tracked ops, 25.5 so; unfrozen 4.1; notes/model-perf.md).
//!
//! The β schedule follows the paper: start small and hold it while the reconstruction loss still
//! falls; once it is flat (the mean of the last window improves on the window before by less than a
//! tolerance), raise β linearly to its maximum. The schedule's state is part of the checkpoint.
//!
//! Deliberate departures from the paper's schedule, for a CPU budget of hours rather than GPU-days:
//! the condition encoders and upscalers train jointly with the levels (end to end from the start,
//! not pretrained as MS-SSIM autoencoders and frozen), and of the 3D terms only the collision term is
//! in the loss (L2 3D, edge and normal losses are not). Both are named in notes/training.md.

use std::path::Path;

use burn::module::Module;
use burn::nn::{Initializer, LinearConfig};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::checkpoint::{load_pyramid, save_pyramid};
use crate::config::{PyramidConfig, UvTarget};
use crate::error::ModelError;
use crate::loss::{collision, kl_divergence, masked_l2};
use crate::noise::{VAE_NORM_STREAM, gaussian};
use crate::pyramid::{Conditions, LevelImages, Pyramid};
use crate::vae_norm::VaeNorm;

/// The settings of a training run (saved in every checkpoint; a resume checks them).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct TrainConfig {
    /// Adam's learning rate (paper: 1e-4) at the first step, and at `decay_steps` (linear between,
    /// constant after; equal to `lr` for a constant rate).
    pub lr: f64,
    #[serde(default)]
    pub lr_end: Option<f64>,
    #[serde(default)]
    pub decay_steps: usize,
    /// Steps of a linear warm-up from 0 to the scheduled rate. Adam's first steps move every weight
    /// by about the rate whatever its gradient, so a fine-tune without one first walks away from the
    /// weights it starts from (measured: validation 9.45 → 10.8-11.3 mm RMS in the first 300 steps
    /// at 2e-4); 0 for none (the paper's, from scratch).
    #[serde(default)]
    pub warmup_steps: usize,
    /// Frames per step (paper: 4).
    pub batch: usize,
    /// β at the start (paper: below 1e-3) and its ceiling.
    pub beta_start: f64,
    pub beta_max: f64,
    /// Steps of the linear ramp from `beta_start` to `beta_max` once the loss is flat.
    pub beta_ramp_steps: usize,
    /// Steps per window of the plateau test, and the relative improvement below which it is flat.
    pub plateau_window: usize,
    pub plateau_tolerance: f64,
    /// Seed of the data order and the posterior noise.
    pub seed: u64,
    /// Train VAE_norm (off: the normals' model keeps its weights, for an ablation without it).
    pub vae_norm: bool,
    /// The levels' decoders see the normals VAE_norm decodes from a prior sample (detached), as at
    /// inference, rather than the simulation's. The paper conditions on the true normals, with
    /// VAE_norm trained to convergence first; trained jointly, an early VAE_norm's normals differ
    /// from the truth, and decoders that only ever saw the truth are then fed a code they never met.
    #[serde(default)]
    pub sampled_normals: bool,
    /// Adam's ε. PyTorch's (and the paper's) 1e-8, not burn's default 1e-5: our losses are in m²
    /// (about 1e-3), so most gradients sit below 1e-5, and an ε of that size shrinks Adam's steps
    /// far below the learning rate (from the same weights and schedule, validation 12.3 mm after
    /// 350 steps with 1e-8 against 16.7 with 1e-5; notes/training.md). Runs saved without the
    /// field used 1e-5 and resume with it.
    #[serde(default = "legacy_adam_epsilon")]
    pub adam_epsilon: f64,
    /// Training motions left out of this run (stems; a stem's `_mirror` goes with it).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub skip_motions: Vec<String>,
    /// The garments this run trains and validates on (names in the training set); empty: all.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub garments: Vec<String>,
    /// Weight of the body collision term (0: off, as in runs saved without it) and its margin ε
    /// (m; the paper's 4 mm).
    #[serde(default)]
    pub collision: f64,
    #[serde(default = "default_collision_eps")]
    pub collision_eps: f64,
    /// The paper's incremental phases: the first `frozen_levels` levels, the condition encoders and
    /// VAE_norm keep their weights (no gradients, no Adam state, no backward pass through them) and
    /// only the finer levels learn, on the residual the frozen ones leave. 0: everything trains.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub frozen_levels: usize,
    /// The condition encoders and VAE_norm keep their weights and every level learns: a fine-tune
    /// of a trained model's levels. Those parts run at the atlas resolution with 7×7 kernels, so
    /// their backward passes are most of a one-level step's cost (notes/model-perf.md), and in a
    /// fine-tune of a model trained on the same kind of images they have little left to learn.
    #[serde(default, skip_serializing_if = "is_false")]
    pub frozen_conditions: bool,
}

/// The device a frozen part's forward pass runs on for a model trained on `device`: the flex
/// autodiff device's inner one, where the fused inference kernels apply (a frozen part records no
/// graph, so nothing is lost); `None` elsewhere (GPU), where burn's ops are the only path anyway.
fn inference_device(device: &Device) -> Option<Device> {
    (*device == Device::flex().autodiff()).then(Device::flex)
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

fn is_false(b: &bool) -> bool {
    !*b
}

fn default_collision_eps() -> f64 {
    0.004
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            lr: 1e-4,
            lr_end: None,
            decay_steps: 0,
            warmup_steps: 0,
            batch: 4,
            beta_start: 1e-4,
            beta_max: 1e-3,
            beta_ramp_steps: 2000,
            plateau_window: 200,
            plateau_tolerance: 0.02,
            seed: 0,
            vae_norm: true,
            sampled_normals: true,
            skip_motions: Vec::new(),
            garments: Vec::new(),
            adam_epsilon: 1e-8,
            collision: 0.0,
            collision_eps: default_collision_eps(),
            frozen_levels: 0,
            frozen_conditions: false,
        }
    }
}

fn legacy_adam_epsilon() -> f64 {
    1e-5
}

/// A batch of training images, every one at the model's atlas resolution.
#[derive(Clone, Debug)]
pub struct TrainBatch {
    /// What the UV image should hold (canonical xyz or offsets, per the config's target) `[B, 3, H, W]`.
    pub target: Tensor<4>,
    /// Template garment xyz `[B, 3, H, W]`.
    pub template: Tensor<4>,
    /// Posed body xyz in canonical space `[B, 3, H, W]`.
    pub body: Tensor<4>,
    /// The simulated garment's canonical normals `[B, 3, H, W]`.
    pub normals: Tensor<4>,
    /// Garment mask `[B, 1, H, W]`.
    pub mask: Tensor<4>,
    /// The body contact planes, for the collision term (needed when its weight is not 0).
    pub contact: Option<BodyContact>,
    /// Each frame's motion cues `[B, cues]`, for a model that reads them.
    pub motion: Option<Tensor<2>>,
}

/// Per pixel, the body's tangent plane nearest the simulated garment, in the pixel's canonical
/// frame (see `loss::collision`).
#[derive(Clone, Debug)]
pub struct BodyContact {
    /// The plane's point, canonical m `[B, 3, H, W]`.
    pub point: Tensor<4>,
    /// Its normal `[B, 3, H, W]` (about unit; zero where no body is within reach).
    pub normal: Tensor<4>,
}

impl TrainBatch {
    /// The conditions (with ground-truth normals) and the per-level images of the reconstruction path:
    /// box-downscaled and masked (the level images feed only the encoders, which the sampling path
    /// never runs; the decoders' conditions are the atlas-resolution images).
    pub fn prepare(&self, config: &PyramidConfig) -> (Conditions, Vec<LevelImages>) {
        let conds = Conditions {
            motion: self.motion.clone(),
            ..Conditions::new(config, self.template.clone(), self.body.clone(), self.mask.clone())
                .with_normals(self.normals.clone())
        };
        let images = conds
            .level_masks
            .iter()
            .map(|m| LevelImages::downscaled(&self.target, &self.template, &self.body, &self.normals, m))
            .collect();
        (conds, images)
    }
}

/// The losses of one step (scalars, for logs).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct StepLosses {
    /// The optimised total.
    pub total: f64,
    /// Masked L2 of each level's prediction (m²).
    pub levels: Vec<f64>,
    /// KL of each level's posterior (nats per sample).
    pub kl: Vec<f64>,
    /// VAE_norm's masked L2 and KL (0 when it is not trained).
    pub normals: f64,
    pub normals_kl: f64,
    /// β this step used.
    pub beta: f64,
    /// The body collision term before its weight (m²; 0 when off).
    #[serde(default)]
    pub collision: f64,
}

impl StepLosses {
    /// The reconstruction term the plateau test watches: the last level's L2.
    pub fn reconstruction(&self) -> f64 {
        self.levels.last().copied().unwrap_or(0.0)
    }
}

/// The β schedule's state.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct BetaSchedule {
    /// Step at which the ramp started (the loss was found flat), if it has.
    pub ramp_from: Option<usize>,
    /// Reconstruction losses of the window being filled.
    pub window: Vec<f64>,
    /// Mean of the last full window.
    pub last_mean: Option<f64>,
}

impl TrainConfig {
    /// The learning rate of `step`.
    pub fn lr_at(&self, step: usize) -> f64 {
        let scheduled = match self.lr_end {
            Some(end) if self.decay_steps > 0 => {
                let t = (step as f64 / self.decay_steps as f64).min(1.0);
                self.lr + t * (end - self.lr)
            }
            _ => self.lr,
        };
        if step < self.warmup_steps {
            scheduled * (step + 1) as f64 / self.warmup_steps as f64
        } else {
            scheduled
        }
    }
}

impl BetaSchedule {
    pub fn beta(&self, c: &TrainConfig, step: usize) -> f64 {
        match self.ramp_from {
            None => c.beta_start,
            Some(s) => {
                let t = ((step - s) as f64 / c.beta_ramp_steps.max(1) as f64).min(1.0);
                c.beta_start + t * (c.beta_max - c.beta_start)
            }
        }
    }

    /// Records the reconstruction loss of `step`; starts the ramp when a window is flat.
    pub fn observe(&mut self, c: &TrainConfig, step: usize, reconstruction: f64) {
        if self.ramp_from.is_some() {
            return;
        }
        self.window.push(reconstruction);
        if self.window.len() < c.plateau_window.max(1) {
            return;
        }
        let mean = self.window.iter().sum::<f64>() / self.window.len() as f64;
        self.window.clear();
        if let Some(prev) = self.last_mean
            && mean > prev * (1.0 - c.plateau_tolerance)
        {
            self.ramp_from = Some(step + 1);
        }
        self.last_mean = Some(mean);
    }
}

/// What a checkpoint stores beside the weights and the optimiser state.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct TrainerState {
    /// Steps taken.
    pub step: usize,
    pub config: TrainConfig,
    pub schedule: BetaSchedule,
}

/// The model, its optimiser and the schedule: one training run.
pub struct Trainer {
    pub model: Pyramid,
    pub pyramid: PyramidConfig,
    optim: ModuleOptimizer,
    pub state: TrainerState,
}

const STATE_FILE: &str = "trainer.json";
const OPTIMISER_FILE: &str = "optimiser.bpk";

impl Trainer {
    /// A fresh run: the model initialised on `device` (an autodiff device).
    pub fn new(pyramid: PyramidConfig, config: TrainConfig, device: &Device) -> Trainer {
        let model = fresh_model(&pyramid, config.seed, device);
        Trainer::from_model(model, pyramid, config)
    }

    /// A run that starts from given weights (fine-tuning, or a later phase); the optimiser starts anew.
    pub fn from_model(model: Pyramid, pyramid: PyramidConfig, config: TrainConfig) -> Trainer {
        Trainer {
            model,
            pyramid,
            optim: adam(&config),
            state: TrainerState {
                step: 0,
                config,
                schedule: BetaSchedule::default(),
            },
        }
    }

    /// One Adam step on `batch` (tensors on the trainer's device).
    pub fn step(&mut self, batch: &TrainBatch) -> Result<StepLosses, ModelError> {
        let c = self.state.config.clone();
        let step = self.state.step;
        let beta = self.state.schedule.beta(&c, step);
        if c.frozen_levels > 0 && c.frozen_levels >= self.model.levels.len() {
            return Err(ModelError::Input {
                name: "frozen_levels".into(),
                message: format!(
                    "{} of the pyramid's {} levels frozen: nothing would train",
                    c.frozen_levels,
                    self.model.levels.len()
                ),
            });
        }
        let frozen = c.frozen_levels > 0 || c.frozen_conditions;
        if frozen {
            self.freeze(c.frozen_levels);
        }
        let train_vae_norm = c.vae_norm && c.frozen_levels == 0 && !c.frozen_conditions;
        let (mut conds, images) = batch.prepare(&self.pyramid);
        // The posterior noise of this step: reproducible from the seed and the step alone.
        let noise = c.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ step as u64;
        let device = batch.mask.device();
        let (z_tb, code) = match inference_device(&device).filter(|_| frozen) {
            // Constants of the step: encoded where the inference kernels run (module doc).
            Some(inner) => {
                let on = |t: &Tensor<4>| t.clone().to_device(&inner);
                let conditions = self.model.conditions.valid();
                let z_tb = conditions.encode_template_body(on(&batch.template), on(&batch.body));
                let normals = if c.sampled_normals {
                    self.sampled_normals(&self.model.vae_norm.valid(), z_tb.clone(), on(&batch.mask), noise)
                } else {
                    on(&batch.normals)
                };
                let code = conditions.with_normals(z_tb.clone(), normals.clone()); // [B, Cc, 8, 4]
                conds.normals = Some(normals.to_device(&device));
                (z_tb.to_device(&device), Some(code.to_device(&device)))
            }
            None => {
                // The template and body code, detached: what VAE_norm reads.
                let z_tb = self
                    .model
                    .conditions
                    .encode_template_body(batch.template.clone(), batch.body.clone())
                    .detach(); // [B, Ct+Cb, 8, 4]
                if c.sampled_normals {
                    let sampled = self.sampled_normals(&self.model.vae_norm, z_tb.clone(), batch.mask.clone(), noise);
                    conds.normals = Some(sampled.detach());
                }
                (z_tb, None)
            }
        };
        let r = self.model.reconstruct_with_code(&conds, &images, Some(noise), code)?;
        let mut losses = StepLosses {
            beta,
            ..StepLosses::default()
        };
        let mut total: Option<Tensor<1>> = None;
        let mut add = |t: Tensor<1>| {
            total = Some(match total.take() {
                None => t,
                Some(s) => s + t,
            })
        };
        for (i, l) in r.levels.iter().enumerate() {
            let l2 = masked_l2(
                l.prediction.clone(),
                images[i].target.clone(),
                conds.level_masks[i].clone(),
            );
            let kl = kl_divergence(&l.posterior);
            losses.levels.push(scalar(&l2));
            losses.kl.push(scalar(&kl));
            add(l2 + kl.mul_scalar(beta));
        }
        let last_res = self.pyramid.levels.last().map(|l| l.resolution);
        if last_res != Some(self.pyramid.atlas) {
            // The last level is below the atlas: its upscaled output is what users get.
            add(masked_l2(r.uv.clone(), batch.target.clone(), batch.mask.clone()));
        }
        if c.collision > 0.0 {
            let contact = batch.contact.as_ref().ok_or_else(|| ModelError::Input {
                name: "batch".into(),
                message: "the collision term needs the body contact images (a training set of format v3)".into(),
            })?;
            let garment = self.pyramid.target.garment(r.uv.clone(), batch.template.clone()); // [B, 3, H, W] m
            let col = collision(
                garment,
                contact.point.clone(),
                contact.normal.clone(),
                batch.mask.clone(),
                c.collision_eps as f32,
            );
            losses.collision = scalar(&col);
            add(col.mul_scalar(c.collision));
        }
        if train_vae_norm {
            let posterior =
                self.model
                    .vae_norm
                    .encode(batch.normals.clone(), batch.template.clone(), batch.body.clone());
            let eps = gaussian(posterior.mean.dims(), noise, VAE_NORM_STREAM, &device);
            let z = posterior.sample(Some(eps)); // [B, Cv, 8, 4]
            let n = self.model.vae_norm.decode(z, z_tb, batch.mask.clone()); // [B, 3, H, W]
            let l2 = masked_l2(n, batch.normals.clone(), batch.mask.clone());
            let kl = kl_divergence(&posterior);
            losses.normals = scalar(&l2);
            losses.normals_kl = scalar(&kl);
            add(l2 + kl.mul_scalar(beta));
        }
        let total = total.expect("at least one level");
        losses.total = scalar(&total);
        if !losses.total.is_finite() {
            return Err(ModelError::Input {
                name: "loss".into(),
                message: format!("not finite at step {step}: {losses:?}"),
            });
        }
        let grads = GradientsParams::from_grads(total.backward(), &self.model);
        let model = self.model.clone();
        self.model = self.optim.step(c.lr_at(step), model, grads);
        self.state.schedule.observe(&c, step, losses.reconstruction());
        self.state.step += 1;
        Ok(losses)
    }

    /// The normals VAE_norm decodes from this step's prior sample, `[B, 3, H, W]` on `z_tb`'s device.
    fn sampled_normals(&self, vae_norm: &VaeNorm, z_tb: Tensor<4>, mask: Tensor<4>, noise: u64) -> Tensor<4> {
        let cv = self.pyramid.vae_norm_latent_channels();
        let [b, _, lh, lw] = z_tb.dims();
        let prior = gaussian([b, cv, lh, lw], !noise, VAE_NORM_STREAM, &z_tb.device());
        vae_norm.decode(prior, z_tb, mask)
    }

    /// Marks the condition encoders, VAE_norm and the first `k` levels (their upscalers with them; none
    /// for `k` = 0) as
    /// constants: burn's autodiff then records none of their ops, and the optimiser, which steps only
    /// the parameters that have a gradient, leaves them as they are. Done before every step, as a
    /// loaded or resumed model's parameters all start tracked.
    fn freeze(&mut self, k: usize) {
        let m = &mut self.model;
        m.conditions = m.conditions.clone().no_grad();
        m.vae_norm = m.vae_norm.clone().no_grad();
        for level in m.levels.iter_mut().take(k) {
            *level = level.clone().no_grad();
        }
    }

    /// Writes the checkpoint to `dir`: the pyramid (loadable by `drape run --model DIR`), the
    /// optimiser's state and the trainer's. Written into a hidden temporary folder and swapped in
    /// (drape_formats::atomic::AtomicDir), so an interrupted save leaves the previous checkpoint whole.
    pub fn save(&self, dir: &Path) -> Result<(), ModelError> {
        let write = |e: drape_formats::atomic::WriteError| ModelError::Io {
            path: e.path,
            source: e.source,
        };
        let tmp = drape_formats::atomic::AtomicDir::create(dir).map_err(write)?;
        save_pyramid(&self.model.valid(), &self.pyramid, tmp.path())?;
        self.optim
            .save(tmp.path().join(OPTIMISER_FILE))
            .map_err(|e| ckpt(tmp.path(), format!("saving the optimiser: {e:?}")))?;
        let json = serde_json::to_string_pretty(&self.state).expect("state serialises");
        std::fs::write(tmp.path().join(STATE_FILE), json).map_err(|e| io(tmp.path(), e))?;
        sync_dir(tmp.path());
        tmp.commit().map_err(write)?;
        Ok(())
    }

    /// Resumes the run saved in `dir` on `device` (autodiff); `config` must equal the saved one.
    pub fn resume(
        dir: &Path,
        pyramid: &PyramidConfig,
        config: &TrainConfig,
        device: &Device,
    ) -> Result<Trainer, ModelError> {
        let path = dir.join(STATE_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| io(&path, e))?;
        let state: TrainerState =
            serde_json::from_str(&text).map_err(|e| ckpt(&path, format!("trainer state: {e}")))?;
        if &state.config != config {
            return Err(ckpt(
                &path,
                format!(
                    "was trained with {:?}; resuming needs the same settings, got {config:?}",
                    state.config
                ),
            ));
        }
        let model = load_pyramid(dir, pyramid, device)?;
        let optim = adam(config)
            .load(dir.join(OPTIMISER_FILE))
            .map_err(|e| ckpt(dir, format!("loading the optimiser: {e:?}")))?;
        Ok(Trainer {
            model,
            pyramid: pyramid.clone(),
            optim,
            state,
        })
    }
}

fn adam(config: &TrainConfig) -> ModuleOptimizer {
    AdamConfig::new().with_epsilon(config.adam_epsilon as f32).init()
}

/// Touches every float parameter, which draws a lazily initialised one now.
struct InitialiseNow;

impl burn::module::ModuleVisitor for InitialiseNow {
    fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
        let _ = param.val();
    }
}

/// The initial weights of a run: seeded, so that they (and so the whole run) follow from the
/// settings; an offset model's level heads are zero, so it starts as the baseline.
pub fn fresh_model(pyramid: &PyramidConfig, seed: u64, device: &Device) -> Pyramid {
    // burn's RNG is one stream per process and its parameters initialise lazily, on first use: two
    // models made at once on two threads (tests, or a pipeline training two) would interleave their
    // draws. One seed-and-initialise at a time, every parameter drawn before the lock is released,
    // keeps each run's weights a function of its seed alone.
    static INIT: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one_at_a_time = INIT.lock().unwrap_or_else(|e| e.into_inner());
    device.seed(seed);
    let mut model = pyramid.init(device);
    model.visit(&mut InitialiseNow);
    if pyramid.target == UvTarget::TemplateOffset {
        zero_heads(&mut model, pyramid, device);
    }
    model
}

/// A model of `pyramid` that starts from `trained`, a checkpoint of its first levels (the paper's
/// incremental phases): the condition encoders, VAE_norm and those levels are `trained`'s, the finer
/// levels fresh (zero heads: they add nothing until trained), and so is a motion-cue embedding the
/// trained model lacks (zero output: it starts as the trained model). A trained level may also be
/// deepened: where `pyramid`'s decoder has more blocks in a stage (the same widths and kernel), the
/// trained blocks come first, keeping their learnt layer scales, and the fresh ones after, each a
/// residual branch scaled by `pyramid`'s layer scale: at the default 1e-6 the deepened model drapes
/// as the trained one did to about that fraction, but the fresh blocks barely train (a 2,500-step
/// run matched the undeepened one's losses to 1e-4, notes/training.md session 20); a larger scale
/// (e.g. 0.1) gives them a say from the first step. `None` when `trained`'s config is not a prefix
/// of `pyramid` (other levels, conditions, atlas, target or motion embedding).
pub fn extend_model(
    trained: Pyramid,
    trained_config: &PyramidConfig,
    pyramid: &PyramidConfig,
    seed: u64,
    device: &Device,
) -> Option<Pyramid> {
    let k = trained_config.levels.len();
    // A level's upscaler may be dropped (trained with the push-pull fill instead): it is no part of
    // what the level computes.
    let same_level = |a: &crate::config::LevelConfig, b: &crate::config::LevelConfig| {
        a.resolution == b.resolution && a.encoder == b.encoder && deepens(&a.decoder, &b.decoder)
    };
    let prefix = k <= pyramid.levels.len()
        && trained_config
            .levels
            .iter()
            .zip(&pyramid.levels)
            .all(|(a, b)| same_level(a, b))
        && trained_config.conditions == pyramid.conditions
        && trained_config.vae_norm == pyramid.vae_norm
        && trained_config.atlas == pyramid.atlas
        && trained_config.latent == pyramid.latent
        && trained_config.target == pyramid.target
        && (trained_config.motion.is_none() || trained_config.motion == pyramid.motion);
    if !prefix {
        return None;
    }
    let mut model = fresh_model(pyramid, seed, device);
    model.conditions = trained.conditions;
    model.vae_norm = trained.vae_norm;
    if trained.motion.is_some() {
        model.motion = trained.motion;
    }
    for (i, mut level) in trained.levels.into_iter().enumerate() {
        if pyramid.levels[i].upscaler.is_none() {
            level.upscaler = None;
        }
        let fresh = std::mem::replace(&mut model.levels[i], level);
        for (stage, fresh) in model.levels[i].decoder.stages.iter_mut().zip(fresh.decoder.stages) {
            let trained_blocks = stage.blocks.blocks.len();
            stage
                .blocks
                .blocks
                .extend(fresh.blocks.blocks.into_iter().skip(trained_blocks));
        }
    }
    Some(model)
}

/// Whether decoder `b` is decoder `a`, or `a` with more blocks in some stages (the layer scale aside:
/// it is only where fresh blocks start).
fn deepens(a: &crate::config::DecoderConfig, b: &crate::config::DecoderConfig) -> bool {
    a.kernel == b.kernel
        && a.output_channels == b.output_channels
        && a.stages.len() == b.stages.len()
        && a.stages
            .iter()
            .zip(&b.stages)
            .all(|(sa, sb)| sa.channels() == sb.channels() && sa.out() == sb.out() && sa.blocks() <= sb.blocks())
}

/// Every level decoder's last per-pixel Linear set to zero, so that a fresh offset model outputs
/// zero: it starts as the baseline and learns only the drape. With the default initialisation the
/// untrained levels' tanh outputs sit at about ±0.6 m (a first masked L2 of 0.37 m² on our data),
/// and at the paper's learning rate most of the first thousand steps go to undoing that.
fn zero_heads(model: &mut Pyramid, pyramid: &PyramidConfig, device: &Device) {
    for (level, lc) in model.levels.iter_mut().zip(&pyramid.levels) {
        let d = &lc.decoder;
        let input = d.stages.last().and_then(|s| s.out()).unwrap_or(d.output_channels);
        level.decoder.head = LinearConfig::new(input, d.output_channels)
            .with_initializer(Initializer::Zeros)
            .init(device);
    }
}

fn scalar(t: &Tensor<1>) -> f64 {
    t.clone().into_scalar::<f32>() as f64
}

fn sync_dir(dir: &Path) {
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            if let Ok(f) = std::fs::File::open(e.path()) {
                let _ = f.sync_all();
            }
        }
    }
}

fn io(path: &Path, source: std::io::Error) -> ModelError {
    ModelError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn ckpt(path: &Path, message: String) -> ModelError {
    ModelError::Checkpoint {
        path: path.to_path_buf(),
        message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_warms_up_then_decays_linearly() {
        let c = TrainConfig {
            lr: 1e-3,
            lr_end: Some(1e-4),
            decay_steps: 100,
            warmup_steps: 10,
            ..TrainConfig::default()
        };
        // Warm-up: (step + 1) / 10 of the decaying rate; then the decay alone.
        assert!((c.lr_at(0) - 1e-4).abs() < 1e-12);
        assert!((c.lr_at(4) - 0.5 * (1e-3 - 0.04 * 9e-4)).abs() < 1e-12);
        assert!((c.lr_at(10) - (1e-3 - 0.1 * 9e-4)).abs() < 1e-12);
        assert!((c.lr_at(100) - 1e-4).abs() < 1e-12);
        assert!((c.lr_at(500) - 1e-4).abs() < 1e-12);
        // None: the schedule as before.
        let c = TrainConfig { warmup_steps: 0, ..c };
        assert!((c.lr_at(0) - 1e-3).abs() < 1e-12);
    }

    #[test]
    fn beta_holds_until_the_loss_is_flat_then_ramps_linearly() {
        let c = TrainConfig {
            beta_start: 1e-4,
            beta_max: 1e-2,
            beta_ramp_steps: 10,
            plateau_window: 4,
            plateau_tolerance: 0.05,
            ..TrainConfig::default()
        };
        let mut s = BetaSchedule::default();
        // Falling by half each window: never flat.
        let mut step = 0;
        for w in 0..3 {
            for _ in 0..4 {
                s.observe(&c, step, 1.0 / f64::powi(2.0, w));
                step += 1;
            }
        }
        assert_eq!(s.ramp_from, None);
        assert_eq!(s.beta(&c, step), 1e-4);
        // A window within 5 % of the last: flat, the ramp starts at the next step.
        for _ in 0..4 {
            s.observe(&c, step, 0.25 * 0.99);
            step += 1;
        }
        assert_eq!(s.ramp_from, Some(step));
        let mid = s.beta(&c, step + 5);
        assert!((mid - (1e-4 + 0.5 * (1e-2 - 1e-4))).abs() < 1e-12, "{mid}");
        assert_eq!(s.beta(&c, step + 100), 1e-2);
    }
}
