//! VAE_norm: a cVAE that generates the normal map at inference, conditioned on the template and body
//! codes.

use burn::prelude::*;

use crate::config::VaeNormConfig;
use crate::decoder::Decoder;
use crate::encoder::{Posterior, VariationalEncoder};

#[derive(Module, Debug)]
pub struct VaeNorm {
    pub encoder: VariationalEncoder,
    pub decoder: Decoder,
}

impl VaeNormConfig {
    pub fn init(&self, device: &Device) -> VaeNorm {
        VaeNorm {
            encoder: self.encoder.init(device),
            decoder: self.decoder.init(device),
        }
    }
}

impl VaeNorm {
    /// Normals `[B, 3, H, W]` from latent `z` `[B, Cv, 8, 4]` and the template+body code.
    pub fn decode(&self, z: Tensor<4>, z_tb: Tensor<4>, mask: Tensor<4>) -> Tensor<4> {
        let z = Tensor::cat(vec![z, z_tb], 1); // [B, Cv + Ct + Cb, 8, 4]
        self.decoder.forward(z) * mask // [B, 3, H, W]
    }

    /// Posterior from the ground-truth normals, template and body images (each `[B, 3, H, W]`).
    pub fn encode(&self, normals: Tensor<4>, template: Tensor<4>, body: Tensor<4>) -> Posterior {
        let x = Tensor::cat(vec![normals, template, body], 1); // [B, 9, H, W]
        self.encoder.forward(x)
    }
}
