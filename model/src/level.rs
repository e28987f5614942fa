//! One pyramid level: a cVAE at one resolution (variational encoder, decoder conditioned on the
//! condition code) and the upscaler to the next resolution.

use burn::prelude::*;

use crate::config::LevelConfig;
use crate::decoder::Decoder;
use crate::encoder::{Posterior, VariationalEncoder};
use crate::upscaler::Upscaler;

#[derive(Module, Debug)]
pub struct PyramidLevel {
    pub encoder: VariationalEncoder,
    pub decoder: Decoder,
    pub upscaler: Option<Upscaler>,
}

impl LevelConfig {
    pub fn init(&self, device: &Device) -> PyramidLevel {
        PyramidLevel {
            encoder: self.encoder.init(device),
            decoder: self.decoder.init(device),
            upscaler: self.upscaler.as_ref().map(|u| u.init(device)),
        }
    }
}

impl PyramidLevel {
    /// Posterior of the latent from the level input `[B, 12, h, w]` (target or residual, template,
    /// body, normals at this resolution).
    pub fn encode(&self, input: Tensor<4>) -> Posterior {
        self.encoder.forward(input) // [B, C, 8, 4] each
    }

    /// Decodes latent `z` `[B, C, 8, 4]` with the condition code `[B, Cc, 8, 4]` into the level's
    /// image `[B, 3, h, w]`, zero outside `mask` `[B, 1, h, w]`.
    pub fn decode(&self, z: Tensor<4>, z_cond: Tensor<4>, mask: Tensor<4>) -> Tensor<4> {
        let z = Tensor::cat(vec![z, z_cond], 1); // [B, C + Cc, 8, 4]
        let x = self.decoder.forward(z); // [B, 3, h, w]
        x * mask // [B, 3, h, w]
    }
}
