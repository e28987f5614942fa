//! The generative multi-resolution pyramid: condition encoders, VAE_norm and the levels, with the
//! sampling path (inference, seeded, stoppable after any level) and the reconstruction path (each
//! level's encoder sees the ground truth; for evaluation and training).

use burn::prelude::*;

use crate::conditions::ConditionEncoders;
use crate::config::PyramidConfig;
use crate::encoder::Posterior;
use crate::error::ModelError;
use crate::level::PyramidLevel;
use crate::motion::MotionEmbedding;
use crate::noise::{VAE_NORM_STREAM, gaussian};
use crate::upscaler::resize_to;
use crate::vae_norm::VaeNorm;

#[derive(Module, Debug)]
pub struct Pyramid {
    pub conditions: ConditionEncoders,
    pub levels: Vec<PyramidLevel>,
    pub vae_norm: VaeNorm,
    /// The motion-cue embedding, when the config has one.
    pub motion: Option<MotionEmbedding>,
}

impl PyramidConfig {
    pub fn init(&self, device: &Device) -> Pyramid {
        Pyramid {
            conditions: self.conditions.init(device),
            levels: self.levels.iter().map(|l| l.init(device)).collect(),
            vae_norm: self.vae_norm.init(device),
            motion: self.motion.map(|m| m.init(self.code_shape(), device)),
        }
    }

    /// `[Cc, h, w]` of the condition code.
    pub fn code_shape(&self) -> [usize; 3] {
        let [h, w] = self.latent_hw();
        [self.condition_channels(), h, w]
    }
}

/// The condition images at atlas resolution and the garment mask at every level.
#[derive(Clone, Debug)]
pub struct Conditions {
    /// Template garment xyz `[B, 3, H, W]`.
    pub template: Tensor<4>,
    /// Posed body xyz `[B, 3, H, W]`.
    pub body: Tensor<4>,
    /// Surface normals `[B, 3, H, W]`; `None` at inference: VAE_norm samples them.
    pub normals: Option<Tensor<4>>,
    /// Garment mask at atlas resolution `[B, 1, H, W]`.
    pub mask: Tensor<4>,
    /// Garment mask at each level's resolution `[B, 1, h, w]`.
    pub level_masks: Vec<Tensor<4>>,
    /// The frame's motion cues `[B, cues]` (`drape_body::motion_cues`), for a model that reads them.
    pub motion: Option<Tensor<2>>,
}

impl Conditions {
    /// Level masks by box-downscaling the atlas mask (a pixel is in when at least half its area is).
    pub fn new(config: &PyramidConfig, template: Tensor<4>, body: Tensor<4>, mask: Tensor<4>) -> Self {
        let level_masks = config
            .levels
            .iter()
            .map(|l| downscale_mask(mask.clone(), l.resolution))
            .collect();
        Self {
            template,
            body,
            normals: None,
            mask,
            level_masks,
            motion: None,
        }
    }

    pub fn with_motion(mut self, cues: Tensor<2>) -> Self {
        self.motion = Some(cues);
        self
    }

    pub fn with_normals(mut self, normals: Tensor<4>) -> Self {
        self.normals = Some(normals);
        self
    }

    fn check(&self, config_levels: usize) -> Result<(), ModelError> {
        let [b, c, h, w] = self.template.dims();
        let want = |name: &str, t: &Tensor<4>, ch: usize| -> Result<(), ModelError> {
            if t.dims() != [b, ch, h, w] {
                return Err(ModelError::Input {
                    name: name.into(),
                    message: format!("shape {:?}, expected {:?}", t.dims(), [b, ch, h, w]),
                });
            }
            Ok(())
        };
        if c != 3 {
            return Err(ModelError::Input {
                name: "template".into(),
                message: format!("{c} channels, expected 3"),
            });
        }
        want("body", &self.body, 3)?;
        want("mask", &self.mask, 1)?;
        if let Some(n) = &self.normals {
            want("normals", n, 3)?;
        }
        if self.level_masks.len() != config_levels {
            return Err(ModelError::Input {
                name: "level_masks".into(),
                message: format!("{} masks for {config_levels} levels", self.level_masks.len()),
            });
        }
        Ok(())
    }
}

/// Box-downscales a `[B, 1, H, W]` mask to `[h, w]` (integer factor) and thresholds at one half.
pub fn downscale_mask(mask: Tensor<4>, size: [usize; 2]) -> Tensor<4> {
    let area = downscale_mean(mask, size); // [B, 1, h, w]
    area.greater_equal_elem(0.5).float()
}

/// Box-downscales `[B, C, H, W]` to `[h, w]` by averaging `H/h × W/w` cells.
pub fn downscale_mean(x: Tensor<4>, size: [usize; 2]) -> Tensor<4> {
    let [b, c, hh, ww] = x.dims();
    let [h, w] = size;
    if [hh, ww] == size {
        return x;
    }
    assert!(
        hh % h == 0 && ww % w == 0,
        "downscale {hh}x{ww} to {h}x{w}: not an integer factor"
    );
    let (fh, fw) = (hh / h, ww / w);
    x.reshape([b * c, h, fh, w, fw]) // [BC, h, fh, w, fw]
        .mean_dim(4)
        .mean_dim(2) // [BC, h, 1, w, 1]
        .reshape([b, c, h, w])
}

/// What to sample: the seed of every latent, and the last level to run (detail control).
#[derive(Clone, Copy, Debug)]
pub struct SampleOptions {
    pub seed: u64,
    /// Stop after this level (0-based); `None` runs all levels.
    pub stop_after: Option<usize>,
}

impl SampleOptions {
    pub fn seed(seed: u64) -> Self {
        Self { seed, stop_after: None }
    }
    pub fn stop_after(mut self, level: usize) -> Self {
        self.stop_after = Some(level);
        self
    }
}

/// The latents of one sampling run.
#[derive(Clone, Debug)]
pub struct Latents {
    /// One `[B, C, 8, 4]` per level.
    pub levels: Vec<Tensor<4>>,
    /// VAE_norm's `[B, Cv, 8, 4]`.
    pub vae_norm: Tensor<4>,
}

/// What one level of the sampling path hands on.
#[derive(Clone, Debug)]
pub struct LevelStep {
    /// The accumulated prediction at this level's resolution `[B, 3, h, w]`, masked.
    pub prediction: Tensor<4>,
    /// The prediction upscaled for the next level `[B, 3, 2h, 2w]`; `None` after the last level.
    pub upscaled: Option<Tensor<4>>,
}

#[derive(Clone, Debug)]
pub struct PyramidOutput {
    /// The accumulated prediction after each level that ran, at that level's resolution, masked.
    pub levels: Vec<Tensor<4>>,
    /// The final UV image at atlas resolution `[B, 3, H, W]`, masked.
    pub uv: Tensor<4>,
    /// The normals image the condition code used (sampled by VAE_norm or given).
    pub normals: Tensor<4>,
}

/// Per-level ground truth of the reconstruction path, all at the level's resolution `[B, 3, h, w]`.
#[derive(Clone, Debug)]
pub struct LevelImages {
    /// Unposed garment xyz (the target).
    pub target: Tensor<4>,
    pub template: Tensor<4>,
    pub body: Tensor<4>,
    pub normals: Tensor<4>,
}

impl LevelImages {
    /// Box-downscaled copies of atlas images, masked by the level mask (a convenience for tests and
    /// benchmarks; the data pipeline makes its own with nearest fill + bicubic).
    pub fn downscaled(
        target: &Tensor<4>,
        template: &Tensor<4>,
        body: &Tensor<4>,
        normals: &Tensor<4>,
        mask: &Tensor<4>,
    ) -> Self {
        let [_, _, h, w] = mask.dims();
        let d = |x: &Tensor<4>| downscale_mean(x.clone(), [h, w]) * mask.clone();
        Self {
            target: d(target),
            template: d(template),
            body: d(body),
            normals: d(normals),
        }
    }
}

#[derive(Clone, Debug)]
pub struct LevelReconstruction {
    /// The accumulated prediction at this level `[B, 3, h, w]`, masked.
    pub prediction: Tensor<4>,
    pub posterior: Posterior,
}

#[derive(Clone, Debug)]
pub struct Reconstruction {
    pub levels: Vec<LevelReconstruction>,
    /// Final UV image at atlas resolution.
    pub uv: Tensor<4>,
}

impl Pyramid {
    /// Replaces every learned upscaler by the deterministic push-pull fill (the upscaler lever:
    /// the upscalers are most of the paper config's sampling FLOPs and only fill the background).
    pub fn use_fill_upscaling(&mut self) {
        for l in &mut self.levels {
            l.upscaler = None;
        }
    }

    /// The seeded latents of every level and of VAE_norm for a batch of `batch`.
    pub fn seeded_latents(&self, batch: usize, seed: u64, latent_hw: [usize; 2], device: &Device) -> Latents {
        let [lh, lw] = latent_hw;
        let levels = self
            .levels
            .iter()
            .enumerate()
            .map(|(i, l)| gaussian([batch, l.decoder_latent_channels(), lh, lw], seed, i as u64, device))
            .collect();
        let cv = self.vae_norm.encoder.mean_branch_channels();
        Latents {
            levels,
            vae_norm: gaussian([batch, cv, lh, lw], seed, VAE_NORM_STREAM, device),
        }
    }

    /// The sampling path: VAE_norm (unless normals are given), the condition code once, then each
    /// level's decoder on a seeded latent, the upscalers between levels.
    pub fn sample(&self, conds: &Conditions, options: SampleOptions) -> Result<PyramidOutput, ModelError> {
        conds.check(self.levels.len())?;
        let device = conds.template.device();
        let [b, _, h, w] = conds.template.dims();
        // Every encoder reduces by the same factor to the latent grid: take it from the template's.
        let r = self.conditions.template.reduction();
        let latents = self.seeded_latents(b, options.seed, [h / r, w / r], &device);
        self.sample_with_latents(conds, &latents, options.stop_after)
    }

    /// The sampling path with given latents (`[B, C, 8, 4]` per level, `[B, Cv, 8, 4]` for VAE_norm).
    pub fn sample_with_latents(
        &self,
        conds: &Conditions,
        latents: &Latents,
        stop_after: Option<usize>,
    ) -> Result<PyramidOutput, ModelError> {
        conds.check(self.levels.len())?;
        if latents.levels.len() != self.levels.len() {
            return Err(ModelError::Input {
                name: "latents".into(),
                message: format!("{} latents for {} levels", latents.levels.len(), self.levels.len()),
            });
        }
        let last = stop_after.unwrap_or(self.levels.len() - 1).min(self.levels.len() - 1);
        let (z_cond, normals) = self.condition_code(conds, &latents.vae_norm)?;
        let mut outputs = Vec::with_capacity(last + 1);
        let mut carry: Option<Tensor<4>> = None;
        for i in 0..=last {
            let step = self.sample_level(i, conds, &z_cond, latents.levels[i].clone(), carry.take(), i == last);
            outputs.push(step.prediction);
            carry = step.upscaled;
        }
        let uv = self.to_atlas(last, outputs[last].clone(), conds);
        Ok(PyramidOutput {
            levels: outputs,
            uv,
            normals,
        })
    }

    /// The condition code `[B, Cc, 8, 4]` and the normals image `[B, 3, H, W]` it used: VAE_norm decodes
    /// `vae_norm_latent` `[B, Cv, 8, 4]` unless `conds` carries normals. Computed once per frame and
    /// shared by every level (the first step of the sampling path, split out so a graph can run the
    /// levels as separate stages).
    pub fn condition_code(
        &self,
        conds: &Conditions,
        vae_norm_latent: &Tensor<4>,
    ) -> Result<(Tensor<4>, Tensor<4>), ModelError> {
        let z_tb = self
            .conditions
            .encode_template_body(conds.template.clone(), conds.body.clone()); // [B, Ct+Cb, 8, 4]
        let normals = match &conds.normals {
            Some(n) => n.clone(),
            None => self
                .vae_norm
                .decode(vae_norm_latent.clone(), z_tb.clone(), conds.mask.clone()), // [B, 3, H, W]
        };
        let code = self.with_motion(self.conditions.with_normals(z_tb, normals.clone()), conds)?;
        Ok((code, normals))
    }

    /// The condition code `[B, Cc, h, w]` shifted by the motion embedding of `conds.motion`; unchanged
    /// for a model without one. A model with one needs the cues (no silent zero: a frame at rest
    /// has cues too, gravity among them).
    fn with_motion(&self, code: Tensor<4>, conds: &Conditions) -> Result<Tensor<4>, ModelError> {
        let Some(embedding) = &self.motion else {
            return Ok(code);
        };
        let cues = conds.motion.clone().ok_or_else(|| ModelError::Input {
            name: "motion".into(),
            message: "the model reads motion cues and none were given".into(),
        })?;
        let [b, c, h, w] = code.dims();
        let want = embedding.hidden.weight.dims()[0];
        if cues.dims() != [b, want] {
            return Err(ModelError::Input {
                name: "motion".into(),
                message: format!("shape {:?}, expected {:?}", cues.dims(), [b, want]),
            });
        }
        Ok(code + embedding.forward(cues, [c, h, w]))
    }

    /// One level of the sampling path: decode `latent` `[B, C, 8, 4]` with the condition code, add the
    /// previous level's upscaled prediction `previous` `[B, 3, h, w]` (None at level 0), and, unless this
    /// is the last level to run, upscale the sum for level `i + 1`.
    pub fn sample_level(
        &self,
        i: usize,
        conds: &Conditions,
        z_cond: &Tensor<4>,
        latent: Tensor<4>,
        previous: Option<Tensor<4>>,
        last: bool,
    ) -> LevelStep {
        let mask = conds.level_masks[i].clone(); // [B, 1, h, w]
        let level_out = self.levels[i].decode(latent, z_cond.clone(), mask.clone()); // [B, 3, h, w]
        let prediction = match previous {
            None => level_out,
            Some(prev) => prev + level_out, // [B, 3, h, w]
        };
        let upscaled = (!last && i + 1 < self.levels.len())
            .then(|| self.upscale(i, prediction.clone(), mask, conds.level_masks[i + 1].clone())); // [B, 3, 2h, 2w]
        LevelStep { prediction, upscaled }
    }

    /// Level `i`'s accumulated prediction brought to atlas resolution `[B, 3, H, W]` and masked (the
    /// last step of the sampling path when it stops after level `i`).
    pub fn prediction_at_atlas(&self, i: usize, prediction: Tensor<4>, conds: &Conditions) -> Tensor<4> {
        self.to_atlas(i, prediction, conds)
    }

    /// The reconstruction path: level 0 encodes the absolute target, later levels the residual to the
    /// upscaled previous prediction. `noise_seed = None` decodes the posterior means.
    pub fn reconstruct(
        &self,
        conds: &Conditions,
        images: &[LevelImages],
        noise_seed: Option<u64>,
    ) -> Result<Reconstruction, ModelError> {
        self.reconstruct_with_code(conds, images, noise_seed, None)
    }

    /// [`Self::reconstruct`], given the condition code of the template, body and normals
    /// `[B, Cc, 8, 4]` where it is known (training with frozen condition encoders computes it on the
    /// inference device); `None` encodes it here.
    pub fn reconstruct_with_code(
        &self,
        conds: &Conditions,
        images: &[LevelImages],
        noise_seed: Option<u64>,
        code: Option<Tensor<4>>,
    ) -> Result<Reconstruction, ModelError> {
        conds.check(self.levels.len())?;
        let normals = conds.normals.clone().ok_or_else(|| ModelError::Input {
            name: "normals".into(),
            message: "the reconstruction path needs the ground-truth normals".into(),
        })?;
        if images.len() != self.levels.len() {
            return Err(ModelError::Input {
                name: "images".into(),
                message: format!("{} level images for {} levels", images.len(), self.levels.len()),
            });
        }
        let device = conds.template.device();
        let code = code.unwrap_or_else(|| {
            let z_tb = self
                .conditions
                .encode_template_body(conds.template.clone(), conds.body.clone());
            self.conditions.with_normals(z_tb, normals)
        });
        let z_cond = self.with_motion(code, conds)?; // [B, Cc, 8, 4]

        let mut levels = Vec::with_capacity(self.levels.len());
        let mut upscaled: Option<Tensor<4>> = None;
        let last = self.levels.len() - 1;
        for (i, (level, img)) in self.levels.iter().zip(images).enumerate() {
            let mask = conds.level_masks[i].clone(); // [B, 1, h, w]
            let target = match &upscaled {
                None => img.target.clone(),
                Some(prev) => img.target.clone() - prev.clone(), // residual [B, 3, h, w]
            };
            let input = Tensor::cat(
                vec![target, img.template.clone(), img.body.clone(), img.normals.clone()],
                1,
            ); // [B, 12, h, w]
            let posterior = level.encode(input); // [B, C, 8, 4]
            let eps = noise_seed.map(|s| gaussian(posterior.mean.dims(), s, i as u64, &device));
            let z = posterior.sample(eps); // [B, C, 8, 4]
            let level_out = level.decode(z, z_cond.clone(), mask.clone()); // [B, 3, h, w]
            let prediction = match upscaled.take() {
                None => level_out,
                Some(prev) => prev + level_out,
            };
            levels.push(LevelReconstruction {
                prediction: prediction.clone(),
                posterior,
            });
            if i < last {
                upscaled = Some(self.upscale(i, prediction, mask, conds.level_masks[i + 1].clone()));
            }
        }
        let final_level = levels[last].prediction.clone();
        let uv = self.to_atlas(last, final_level, conds);
        Ok(Reconstruction { levels, uv })
    }

    /// Level `i`'s upscaler fills the background (a level without one: the deterministic
    /// push-pull fill), then bilinear ×2 and the next mask.
    fn upscale(&self, i: usize, x: Tensor<4>, mask: Tensor<4>, next_mask: Tensor<4>) -> Tensor<4> {
        let [_, _, h, w] = next_mask.dims();
        let filled = match &self.levels[i].upscaler {
            Some(up) => up.fill(x, mask), // [B, 3, h/2, w/2]
            None => crate::upscaler::push_pull_fill(x, mask),
        };
        resize_to(filled, [h, w]) * next_mask // [B, 3, h, w]
    }

    /// The prediction of level `i` brought to atlas resolution and masked.
    fn to_atlas(&self, i: usize, x: Tensor<4>, conds: &Conditions) -> Tensor<4> {
        let [_, _, h, w] = conds.mask.dims();
        if x.dims()[2..] == [h, w] {
            return x * conds.mask.clone();
        }
        self.upscale(i, x, conds.level_masks[i].clone(), conds.mask.clone()) // [B, 3, H, W]
    }
}

impl crate::encoder::VariationalEncoder {
    /// Channels of the latent this encoder produces.
    pub fn mean_branch_channels(&self) -> usize {
        self.trunk.stages.last().map(|s| s.blocks.channels()).unwrap_or(0)
    }
}

impl PyramidLevel {
    /// Latent channels the decoder expects besides the condition code.
    pub fn decoder_latent_channels(&self) -> usize {
        self.encoder.mean_branch_channels()
    }
}
