//! Serde configs of every network (DESIGN.md §2). One `PyramidConfig` describes the whole model; the
//! shipped ones live in `samples/models/` (`paper`, `small`) and are embedded here.
//!
//! A stage is `[in, out, blocks]`: `blocks` ConvNeXt blocks at `in` channels, then (encoder) a
//! LayerNorm + conv k2 s2 down to `out`, or (decoder) an upsampling to `out` (stage 0: transposed conv
//! k4 s4 then LayerNorm; later stages: LayerNorm then transposed conv k2 s2). The last encoder stage
//! has `out = null` (no downsampling).

use burn::prelude::Tensor;
use serde::{Deserialize, Serialize};

use crate::error::ModelError;

/// `[in, out, blocks]`; `out = None` only for the last encoder stage.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stage(pub usize, pub Option<usize>, pub usize);

impl Stage {
    pub fn channels(&self) -> usize {
        self.0
    }
    pub fn out(&self) -> Option<usize> {
        self.1
    }
    pub fn blocks(&self) -> usize {
        self.2
    }
}

fn default_layer_scale() -> f64 {
    1e-6
}

/// The ConvNeXt encoder trunk: stem conv k4 s4 + LayerNorm, stages, tanh.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct EncoderConfig {
    pub input_channels: usize,
    pub kernel: usize,
    pub stages: Vec<Stage>,
    #[serde(default = "default_layer_scale")]
    pub layer_scale: f64,
}

impl EncoderConfig {
    /// Channels the trunk ends at (the last stage's width).
    pub fn output_channels(&self) -> usize {
        self.stages.last().map(|s| s.channels()).unwrap_or(0)
    }
    /// Spatial reduction factor: 4 for the stem, ×2 per downsampling.
    pub fn reduction(&self) -> usize {
        4 << self.stages.iter().filter(|s| s.out().is_some()).count()
    }
}

/// Mirror of the encoder with transposed convolutions, then a per-pixel Linear(out→3) and tanh.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct DecoderConfig {
    pub kernel: usize,
    pub stages: Vec<Stage>,
    /// Channels of the image it ends at (3: xyz).
    #[serde(default = "three")]
    pub output_channels: usize,
    #[serde(default = "default_layer_scale")]
    pub layer_scale: f64,
}

fn three() -> usize {
    3
}

impl DecoderConfig {
    pub fn input_channels(&self) -> usize {
        self.stages.first().map(|s| s.channels()).unwrap_or(0)
    }
    /// Spatial growth factor: 4 for stage 0, ×2 per later stage.
    pub fn growth(&self) -> usize {
        if self.stages.is_empty() {
            0
        } else {
            4 << (self.stages.len() - 1)
        }
    }
}

/// A variational encoder: trunk + mean and log-variance branches of `branch_blocks` blocks each.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct VariationalEncoderConfig {
    pub trunk: EncoderConfig,
    pub branch_blocks: usize,
}

/// A frozen condition encoder (pretrained as an autoencoder with `decoder`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ConditionConfig {
    pub encoder: EncoderConfig,
    /// The autoencoder's decoder, used only for pretraining.
    pub decoder: DecoderConfig,
    /// The authors' encoder applies tanh twice (once in the trunk, once in the wrapper); kept so that
    /// their published weights give their outputs.
    #[serde(default)]
    pub double_tanh: bool,
}

/// The background-filling upscaler between levels.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct UpscalerConfig {
    pub kernel: usize,
    /// Hidden widths; a last conv goes back to 3 channels with tanh (paper: 256, 128, 64, 32).
    pub channels: Vec<usize>,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct LevelConfig {
    /// `[H, W]` of the level's UV image.
    pub resolution: [usize; 2],
    pub encoder: VariationalEncoderConfig,
    pub decoder: DecoderConfig,
    /// Upscaler to the next level (or to the atlas when this is the last level below it).
    #[serde(default)]
    pub upscaler: Option<UpscalerConfig>,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ConditionsConfig {
    pub template: ConditionConfig,
    pub body: ConditionConfig,
    pub normals: ConditionConfig,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct VaeNormConfig {
    pub encoder: VariationalEncoderConfig,
    pub decoder: DecoderConfig,
}

/// The motion-cue embedding (`drape_body::motion_cues`, beyond the paper): the cue vector of a
/// frame through Linear(cues → hidden), GELU, Linear(hidden → Cc·h·w), added to the condition code
/// `[Cc, h, w]` that every level decoder reads. Its last layer starts at zero, so a trained model
/// given cues starts exactly where it was.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
pub struct MotionConfig {
    /// Numbers per frame (`drape_body::motion_cues::CUES`).
    pub cues: usize,
    pub hidden: usize,
    /// The cues' definition (`drape_body::motion_cues::CUES_VERSION`) the model was trained on; 1
    /// for models saved before it was recorded (the first definition).
    #[serde(default = "first_cues_version")]
    pub version: u32,
}

fn first_cues_version() -> u32 {
    1
}

/// The whole generative pyramid.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct PyramidConfig {
    pub name: String,
    /// `[H, W]` of the full UV atlas the conditions are encoded at.
    pub atlas: [usize; 2],
    /// `[C, h, w]` of every level's latent.
    pub latent: [usize; 3],
    pub levels: Vec<LevelConfig>,
    pub conditions: ConditionsConfig,
    pub vae_norm: VaeNormConfig,
    /// What the UV image holds: absolute canonical coordinates (the paper's) or the offset of the
    /// canonical garment from its template. Left out of the JSON when absolute, so the paper's
    /// configs and the authors' checkpoints read unchanged.
    #[serde(default, skip_serializing_if = "UvTarget::is_absolute")]
    pub target: UvTarget,
    /// The motion cues added to the condition code; left out of the JSON when none (the paper's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<MotionConfig>,
}

/// What the pyramid's UV image (its target and its output) holds, in metres, canonical space.
///
/// `TemplateOffset` is this project's choice for the shipped models: level 0 predicts `G_c − T`
/// instead of `G_c`, so a network that outputs zero is exactly the skinned-template baseline (the
/// template is added per vertex after read-back, so it carries no UV resampling error), the last
/// tanh works on centimetre offsets rather than body-sized coordinates it could not reach (tanh ends
/// at ±1 m, a canonical shoulder sits 1.4 m up), and everything the small CPU budget learns is
/// drape rather than re-encoding the template through an 8×4 bottleneck.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum UvTarget {
    #[default]
    Absolute,
    TemplateOffset,
}

impl UvTarget {
    pub fn is_absolute(&self) -> bool {
        *self == UvTarget::Absolute
    }

    /// The canonical garment image `[B, 3, H, W]` (m) a UV image `uv` of this kind stands for, given
    /// the template image `template` `[B, 3, H, W]`.
    pub fn garment(&self, uv: Tensor<4>, template: Tensor<4>) -> Tensor<4> {
        match self {
            UvTarget::Absolute => uv,
            UvTarget::TemplateOffset => template + uv,
        }
    }
}

/// The paper's configuration (four levels up to 512×256, ~40.4M parameters).
pub const PAPER_JSON: &str = include_str!("../../samples/models/paper.json");
/// A CPU-trainable configuration with the same structure (three levels up to 256×128).
pub const SMALL_JSON: &str = include_str!("../../samples/models/small.json");

impl PyramidConfig {
    pub fn paper() -> Self {
        Self::from_json(PAPER_JSON, "samples/models/paper.json").expect("embedded paper config is valid")
    }

    pub fn small() -> Self {
        Self::from_json(SMALL_JSON, "samples/models/small.json").expect("embedded small config is valid")
    }

    /// `paper`, `small`, or a path to a JSON file.
    pub fn named_or_file(name: &str) -> Result<Self, ModelError> {
        match name {
            "paper" => Ok(Self::paper()),
            "small" => Ok(Self::small()),
            path => {
                let text = std::fs::read_to_string(path).map_err(|e| ModelError::Io {
                    path: path.into(),
                    source: e,
                })?;
                Self::from_json(&text, path)
            }
        }
    }

    pub fn from_json(text: &str, origin: &str) -> Result<Self, ModelError> {
        let config: Self = serde_json::from_str(text).map_err(|e| ModelError::Config {
            origin: origin.into(),
            message: e.to_string(),
        })?;
        config.validate().map_err(|message| ModelError::Config {
            origin: origin.into(),
            message,
        })?;
        Ok(config)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("config serialises")
    }

    /// Channels of the condition code (template + body + normals), 128 in the paper.
    pub fn condition_channels(&self) -> usize {
        let c = &self.conditions;
        c.template.encoder.output_channels() + c.body.encoder.output_channels() + c.normals.encoder.output_channels()
    }

    pub fn latent_channels(&self) -> usize {
        self.latent[0]
    }

    pub fn latent_hw(&self) -> [usize; 2] {
        [self.latent[1], self.latent[2]]
    }

    /// Channels of the VAE_norm latent.
    pub fn vae_norm_latent_channels(&self) -> usize {
        self.vae_norm.encoder.trunk.output_channels()
    }

    /// Checks that every part's channels chain, every encoder ends at the latent grid and every
    /// decoder grows back to its resolution. The message names the part and field.
    pub fn validate(&self) -> Result<(), String> {
        let [lh, lw] = self.latent_hw();
        if self.levels.is_empty() {
            return Err("levels: at least one level is needed".into());
        }
        let cond = self.condition_channels();
        let check_encoder = |name: &str, e: &EncoderConfig, res: [usize; 2]| -> Result<(), String> {
            check_stages(name, &e.stages, true)?;
            if e.kernel.is_multiple_of(2) {
                return Err(format!("{name}.kernel: must be odd, is {}", e.kernel));
            }
            let r = e.reduction();
            if res[0] != lh * r || res[1] != lw * r {
                return Err(format!(
                    "{name}.stages: {}x{} reduced by {r} is not the latent grid {lh}x{lw}",
                    res[0], res[1]
                ));
            }
            Ok(())
        };
        let check_decoder = |name: &str, d: &DecoderConfig, input: usize, res: [usize; 2]| -> Result<(), String> {
            check_stages(name, &d.stages, false)?;
            if d.input_channels() != input {
                return Err(format!(
                    "{name}.stages[0]: input is {}, expected {input}",
                    d.input_channels()
                ));
            }
            let g = d.growth();
            if res[0] != lh * g || res[1] != lw * g {
                return Err(format!(
                    "{name}.stages: latent {lh}x{lw} grown by {g} is not {}x{}",
                    res[0], res[1]
                ));
            }
            Ok(())
        };
        for (i, level) in self.levels.iter().enumerate() {
            let name = format!("levels[{i}]");
            if level.encoder.trunk.input_channels != 12 {
                return Err(format!(
                    "{name}.encoder.trunk.input_channels: must be 12 (4 images × xyz)"
                ));
            }
            check_encoder(&format!("{name}.encoder.trunk"), &level.encoder.trunk, level.resolution)?;
            if level.encoder.trunk.output_channels() != self.latent_channels() {
                return Err(format!(
                    "{name}.encoder: ends at {} channels, latent has {}",
                    level.encoder.trunk.output_channels(),
                    self.latent_channels()
                ));
            }
            check_decoder(
                &format!("{name}.decoder"),
                &level.decoder,
                self.latent_channels() + cond,
                level.resolution,
            )?;
            if i > 0 {
                let prev = self.levels[i - 1].resolution;
                if level.resolution != [prev[0] * 2, prev[1] * 2] {
                    return Err(format!("{name}.resolution: must double the previous level's"));
                }
            }
            let last = i + 1 == self.levels.len();
            let needs_upscaler = !last || level.resolution != self.atlas;
            if needs_upscaler && level.upscaler.is_none() {
                return Err(format!("{name}.upscaler: needed to reach the next resolution"));
            }
            // Below the atlas by a power of two (the paper's last level is half of it; a pyramid of
            // the first levels of an incremental run ends lower), so the upscaler's bilinear resize
            // keeps the pixel grid's alignment.
            let [h, w] = level.resolution;
            let factor = self.atlas[0] / h.max(1);
            if last
                && (!self.atlas[0].is_multiple_of(h.max(1))
                    || !factor.is_power_of_two()
                    || self.atlas != [h * factor, w * factor])
            {
                return Err(format!(
                    "{name}: the last level must be the atlas resolution divided by a power of two"
                ));
            }
        }
        for (name, c) in [
            ("conditions.template", &self.conditions.template),
            ("conditions.body", &self.conditions.body),
            ("conditions.normals", &self.conditions.normals),
        ] {
            if c.encoder.input_channels != 3 {
                return Err(format!("{name}.encoder.input_channels: must be 3"));
            }
            check_encoder(&format!("{name}.encoder"), &c.encoder, self.atlas)?;
            check_decoder(
                &format!("{name}.decoder"),
                &c.decoder,
                c.encoder.output_channels(),
                self.atlas,
            )?;
        }
        let v = &self.vae_norm;
        if v.encoder.trunk.input_channels != 9 {
            return Err("vae_norm.encoder.trunk.input_channels: must be 9 (normals, template, body)".into());
        }
        check_encoder("vae_norm.encoder.trunk", &v.encoder.trunk, self.atlas)?;
        let tb = self.conditions.template.encoder.output_channels() + self.conditions.body.encoder.output_channels();
        check_decoder(
            "vae_norm.decoder",
            &v.decoder,
            self.vae_norm_latent_channels() + tb,
            self.atlas,
        )?;
        if let Some(m) = &self.motion
            && (m.cues == 0 || m.hidden == 0)
        {
            return Err(format!(
                "motion: cues and hidden must be > 0, are {} and {}",
                m.cues, m.hidden
            ));
        }
        Ok(())
    }
}

fn check_stages(name: &str, stages: &[Stage], encoder: bool) -> Result<(), String> {
    if stages.is_empty() {
        return Err(format!("{name}.stages: empty"));
    }
    for (i, w) in stages.windows(2).enumerate() {
        match w[0].out() {
            Some(out) if out == w[1].channels() => {}
            Some(out) => {
                return Err(format!(
                    "{name}.stages[{i}]: out {out} but stage {} takes {}",
                    i + 1,
                    w[1].channels()
                ));
            }
            None => {
                return Err(format!(
                    "{name}.stages[{i}]: only the last encoder stage may have out = null"
                ));
            }
        }
    }
    let last = stages[stages.len() - 1];
    if encoder && last.out().is_some() {
        return Err(format!("{name}.stages: the last encoder stage must have out = null"));
    }
    if !encoder && last.out().is_none() {
        return Err(format!("{name}.stages: every decoder stage needs an out"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_configs_parse_and_validate() {
        let paper = PyramidConfig::paper();
        assert_eq!(paper.levels.len(), 4);
        assert_eq!(paper.latent, [128, 8, 4]);
        assert_eq!(paper.condition_channels(), 128);
        assert_eq!(paper.levels[0].decoder.input_channels(), 256);
        let small = PyramidConfig::small();
        assert!(small.levels.len() >= 2);
    }

    #[test]
    fn config_round_trips_through_json() {
        let paper = PyramidConfig::paper();
        let back = PyramidConfig::from_json(&paper.to_json(), "round trip").unwrap();
        assert_eq!(paper, back);
    }

    #[test]
    fn broken_chain_is_named() {
        let mut c = PyramidConfig::small();
        c.levels[0].decoder.stages[0].1 = Some(7);
        let err = c.validate().unwrap_err();
        assert!(err.contains("levels[0].decoder.stages[0]"), "{err}");
    }

    #[test]
    fn first_levels_are_a_pyramid_and_the_last_level_must_divide_the_atlas() {
        let mut c = PyramidConfig::small();
        c.levels.truncate(1); // 64×32 on a 256×128 atlas: a factor of four
        c.validate().unwrap();
        let mut odd = PyramidConfig::small();
        odd.atlas = [192, 96]; // 64×32 is a third of it
        odd.levels.truncate(1);
        let err = odd.validate().unwrap_err();
        assert!(err.contains("divided by a power of two"), "{err}");
        let mut skew = PyramidConfig::small();
        skew.levels.truncate(1);
        skew.atlas = [256, 64]; // another factor across than down
        assert!(skew.validate().is_err());
    }

    #[test]
    fn wrong_depth_is_rejected() {
        let mut c = PyramidConfig::paper();
        c.levels[3].encoder.trunk.stages.remove(0);
        c.levels[3].encoder.trunk.stages[0].0 = 16;
        let err = c.validate().unwrap_err();
        assert!(err.contains("latent grid"), "{err}");
    }
}
