//! Encoders: the ConvNeXt trunk (stem conv k4 s4 + LayerNorm, stages with LayerNorm + conv k2 s2
//! downsampling, tanh), the frozen condition encoder and the variational encoder with mean and
//! log-variance branches.

use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::prelude::*;

use crate::block::{BlockStack, LayerNorm2d, LayerNorm2dConfig};
use crate::config::{EncoderConfig, VariationalEncoderConfig};
use crate::patch_conv;

/// Stem: conv k4 s4 then LayerNorm.
#[derive(Module, Debug)]
pub struct Stem {
    pub conv: Conv2d,
    pub norm: LayerNorm2d,
}

/// LayerNorm then conv k2 s2.
#[derive(Module, Debug)]
pub struct Downsample {
    pub norm: LayerNorm2d,
    pub conv: Conv2d,
}

#[derive(Module, Debug)]
pub struct EncoderStage {
    pub blocks: BlockStack,
    pub downsample: Option<Downsample>,
}

/// The ConvNeXt encoder trunk; ends with tanh.
#[derive(Module, Debug)]
pub struct ConvNextEncoder {
    pub stem: Stem,
    pub stages: Vec<EncoderStage>,
}

impl EncoderConfig {
    pub fn init(&self, device: &Device) -> ConvNextEncoder {
        let c0 = self.stages[0].channels();
        let stem = Stem {
            conv: Conv2dConfig::new([self.input_channels, c0], [4, 4])
                .with_stride([4, 4])
                .with_padding(PaddingConfig2d::Valid)
                .init(device),
            norm: LayerNorm2dConfig::new(c0).init(device),
        };
        let stages = self
            .stages
            .iter()
            .map(|s| EncoderStage {
                blocks: BlockStack::new(s.channels(), self.kernel, s.blocks(), self.layer_scale, device),
                downsample: s.out().map(|out| Downsample {
                    norm: LayerNorm2dConfig::new(s.channels()).init(device),
                    conv: Conv2dConfig::new([s.channels(), out], [2, 2])
                        .with_stride([2, 2])
                        .with_padding(PaddingConfig2d::Valid)
                        .init(device),
                }),
            })
            .collect();
        ConvNextEncoder { stem, stages }
    }
}

impl ConvNextEncoder {
    /// `[B, Cin, H, W]` → `[B, C, H/r, W/r]` with r = 4·2^(downsamplings).
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let x = patch_conv::conv(&self.stem.conv, x); // [B, C0, H/4, W/4]
        let mut x = self.stem.norm.forward(x); // [B, C0, H/4, W/4]
        for stage in &self.stages {
            x = stage.blocks.forward(x); // [B, Ci, h, w]
            if let Some(down) = &stage.downsample {
                x = down.norm.forward(x); // [B, Ci, h, w]
                x = patch_conv::conv(&down.conv, x); // [B, Ci+1, h/2, w/2]
            }
        }
        crate::activation::tanh(x) // [B, C, 8, 4]
    }
}

/// A condition encoder (template garment, posed body or normals → code at the latent grid).
#[derive(Module, Debug)]
pub struct ConditionEncoder {
    pub trunk: ConvNextEncoder,
    pub double_tanh: bool,
}

impl ConditionEncoder {
    pub fn new(config: &EncoderConfig, double_tanh: bool, device: &Device) -> Self {
        Self {
            trunk: config.init(device),
            double_tanh,
        }
    }

    /// Spatial reduction factor from the image to the code.
    pub fn reduction(&self) -> usize {
        4 << self.trunk.stages.iter().filter(|s| s.downsample.is_some()).count()
    }

    /// `[B, 3, H, W]` → `[B, Cc, 8, 4]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let z = self.trunk.forward(x); // [B, Cc, 8, 4]
        if self.double_tanh {
            crate::activation::tanh(z)
        } else {
            z
        }
    }
}

/// Mean and log-variance of a latent, each `[B, C, 8, 4]`.
#[derive(Clone, Debug)]
pub struct Posterior {
    pub mean: Tensor<4>,
    pub log_var: Tensor<4>,
}

impl Posterior {
    /// `mean + eps · exp(log_var / 2)`; `eps = None` gives the mean (deterministic reconstruction).
    pub fn sample(&self, eps: Option<Tensor<4>>) -> Tensor<4> {
        match eps {
            Some(eps) => self.mean.clone() + eps * self.log_var.clone().mul_scalar(0.5).exp(),
            None => self.mean.clone(),
        }
    }
}

#[derive(Module, Debug)]
pub struct VariationalEncoder {
    pub trunk: ConvNextEncoder,
    pub mean_branch: BlockStack,
    pub var_branch: BlockStack,
}

impl VariationalEncoderConfig {
    pub fn init(&self, device: &Device) -> VariationalEncoder {
        let c = self.trunk.output_channels();
        let k = self.trunk.kernel;
        VariationalEncoder {
            trunk: self.trunk.init(device),
            mean_branch: BlockStack::new(c, k, self.branch_blocks, self.trunk.layer_scale, device),
            var_branch: BlockStack::new(c, k, self.branch_blocks, self.trunk.layer_scale, device),
        }
    }
}

impl VariationalEncoder {
    /// `[B, Cin, H, W]` → posterior over `[B, C, 8, 4]`.
    pub fn forward(&self, x: Tensor<4>) -> Posterior {
        let h = self.trunk.forward(x); // [B, C, 8, 4]
        let mean = self.mean_branch.forward(h.clone()); // [B, C, 8, 4]
        let log_var = self.var_branch.forward(h); // [B, C, 8, 4]
        Posterior { mean, log_var }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Stage;
    use crate::test_util::{device, rand_tensor};

    #[test]
    fn trunk_reaches_the_latent_grid_and_is_bounded() {
        let dev = device();
        let cfg = EncoderConfig {
            input_channels: 12,
            kernel: 3,
            stages: vec![Stage(8, Some(16), 1), Stage(16, None, 1)],
            layer_scale: 1e-6,
        };
        let enc = cfg.init(&dev);
        let y = enc.forward(rand_tensor([2, 12, 64, 32], 3, &dev).mul_scalar(10.0));
        assert_eq!(y.dims(), [2, 16, 8, 4]);
        assert!(y.abs().max().into_scalar::<f32>() <= 1.0);
    }

    #[test]
    fn posterior_sample_is_mean_without_noise_and_shifts_with_it() {
        let dev = device();
        let mean = rand_tensor([1, 2, 8, 4], 1, &dev);
        let log_var = Tensor::<4>::full([1, 2, 8, 4], 2.0f32.ln() * 2.0, &dev); // std = 2
        let p = Posterior {
            mean: mean.clone(),
            log_var,
        };
        let d0 = (p.sample(None) - mean.clone()).abs().max().into_scalar::<f32>();
        assert_eq!(d0, 0.0);
        let eps = Tensor::<4>::ones([1, 2, 8, 4], &dev);
        let d1 = (p.sample(Some(eps)) - mean).mean().into_scalar::<f32>();
        assert!((d1 - 2.0).abs() < 1e-5, "{d1}");
    }
}
