//! The decoder: mirror of the encoder with transposed convolutions. Stage (cin, cout, n) runs n
//! blocks at cin, then upsamples cin → cout: stage 0 by a transposed conv k4 s4 then LayerNorm, later
//! stages by LayerNorm then a transposed conv k2 s2. Ends with a per-pixel Linear(cout → 3) and tanh;
//! the caller multiplies by the mask.

use burn::nn::Linear;
use burn::nn::LinearConfig;
use burn::nn::conv::{ConvTranspose2d, ConvTranspose2dConfig};
use burn::prelude::*;

use crate::block::{BlockStack, LayerNorm2d, LayerNorm2dConfig};
use crate::config::DecoderConfig;
use crate::patch_conv;

/// Upsampling after a decoder stage. Stage 0: `conv` then `norm`; later stages: `norm` then `conv`.
#[derive(Module, Debug)]
pub struct Upsample {
    pub conv: ConvTranspose2d,
    pub norm: LayerNorm2d,
    pub norm_first: bool,
}

#[derive(Module, Debug)]
pub struct DecoderStage {
    pub blocks: BlockStack,
    pub upsample: Upsample,
}

#[derive(Module, Debug)]
pub struct Decoder {
    pub stages: Vec<DecoderStage>,
    /// Per-pixel Linear to the output channels.
    pub head: Linear,
}

impl DecoderConfig {
    pub fn init(&self, device: &Device) -> Decoder {
        let stages: Vec<DecoderStage> = self
            .stages
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let cin = s.channels();
                let cout = s.out().expect("validated: decoder stages have an out");
                let (k, norm_first, norm_ch) = if i == 0 { (4, false, cout) } else { (2, true, cin) };
                DecoderStage {
                    blocks: BlockStack::new(cin, self.kernel, s.blocks(), self.layer_scale, device),
                    upsample: Upsample {
                        conv: ConvTranspose2dConfig::new([cin, cout], [k, k])
                            .with_stride([k, k])
                            .init(device),
                        norm: LayerNorm2dConfig::new(norm_ch).init(device),
                        norm_first,
                    },
                }
            })
            .collect();
        let last = self.stages.last().and_then(|s| s.out()).unwrap_or(self.output_channels);
        Decoder {
            stages,
            head: LinearConfig::new(last, self.output_channels).init(device),
        }
    }
}

impl Decoder {
    /// `[B, Cin, 8, 4]` → `[B, 3, H, W]` in (-1, 1).
    pub fn forward(&self, mut x: Tensor<4>) -> Tensor<4> {
        for stage in &self.stages {
            x = stage.blocks.forward(x); // [B, Ci, h, w]
            let up = &stage.upsample;
            x = if up.norm_first {
                patch_conv::conv_transpose(&up.conv, up.norm.forward(x)) // [B, Ci+1, 2h, 2w]
            } else {
                up.norm.forward(patch_conv::conv_transpose(&up.conv, x)) // [B, Ci+1, 4h, 4w]
            };
        }
        let x = x.permute([0, 2, 3, 1]); // [B, H, W, C]
        let x = self.head.forward(x); // [B, H, W, 3]
        crate::activation::tanh(x.permute([0, 3, 1, 2])) // [B, 3, H, W]
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{DecoderConfig, Stage};
    use crate::test_util::{device, rand_tensor};

    #[test]
    fn decoder_grows_latent_to_resolution() {
        let dev = device();
        let cfg = DecoderConfig {
            kernel: 3,
            stages: vec![Stage(16, Some(8), 1), Stage(8, Some(4), 1), Stage(4, Some(3), 1)],
            output_channels: 3,
            layer_scale: 1e-6,
        };
        let dec = cfg.init(&dev);
        let y = dec.forward(rand_tensor([2, 16, 8, 4], 5, &dev));
        assert_eq!(y.dims(), [2, 3, 128, 64]);
        assert!(y.abs().max().into_scalar::<f32>() < 1.0);
    }
}
