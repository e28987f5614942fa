//! The three frozen condition encoders (template garment, posed body, normals), computed once at
//! atlas resolution and shared by all levels, and the autoencoders they are pretrained in.

use burn::prelude::*;

use crate::config::{ConditionConfig, ConditionsConfig};
use crate::decoder::Decoder;
use crate::encoder::ConditionEncoder;

#[derive(Module, Debug)]
pub struct ConditionEncoders {
    pub template: ConditionEncoder,
    pub body: ConditionEncoder,
    pub normals: ConditionEncoder,
}

impl ConditionsConfig {
    pub fn init(&self, device: &Device) -> ConditionEncoders {
        let enc = |c: &ConditionConfig| ConditionEncoder::new(&c.encoder, c.double_tanh, device);
        ConditionEncoders {
            template: enc(&self.template),
            body: enc(&self.body),
            normals: enc(&self.normals),
        }
    }
}

impl ConditionEncoders {
    /// Template and body codes concatenated, `[B, Ct + Cb, 8, 4]` (VAE_norm's condition).
    pub fn encode_template_body(&self, template: Tensor<4>, body: Tensor<4>) -> Tensor<4> {
        let zt = self.template.forward(template); // [B, Ct, 8, 4]
        let zb = self.body.forward(body); // [B, Cb, 8, 4]
        Tensor::cat(vec![zt, zb], 1) // [B, Ct + Cb, 8, 4]
    }

    /// The full condition code from the template-and-body code and the normals image.
    pub fn with_normals(&self, z_tb: Tensor<4>, normals: Tensor<4>) -> Tensor<4> {
        let zn = self.normals.forward(normals); // [B, Cn, 8, 4]
        Tensor::cat(vec![z_tb, zn], 1) // [B, Cc, 8, 4]
    }
}

/// A condition encoder with the decoder it is pretrained with (MS-SSIM reconstruction), then frozen.
#[derive(Module, Debug)]
pub struct ConditionAutoencoder {
    pub encoder: ConditionEncoder,
    pub decoder: Decoder,
}

impl ConditionConfig {
    pub fn init_autoencoder(&self, device: &Device) -> ConditionAutoencoder {
        ConditionAutoencoder {
            encoder: ConditionEncoder::new(&self.encoder, self.double_tanh, device),
            decoder: self.decoder.init(device),
        }
    }
}

impl ConditionAutoencoder {
    /// `[B, 3, H, W]` → reconstruction `[B, 3, H, W]`, zero outside `mask` `[B, 1, H, W]`.
    pub fn forward(&self, x: Tensor<4>, mask: Tensor<4>) -> Tensor<4> {
        let z = self.encoder.forward(x); // [B, Cc, 8, 4]
        self.decoder.forward(z) * mask // [B, 3, H, W]
    }
}
