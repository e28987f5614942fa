//! The motion-cue embedding ([`MotionConfig`]): a frame's cue vector (the root's effective gravity,
//! spin and velocity, `drape_body::motion_cues`) mapped to an additive shift of the condition code
//! that every level decoder reads, per latent cell and channel.

use burn::nn::{Initializer, Linear, LinearConfig};
use burn::prelude::*;

use crate::config::MotionConfig;

#[derive(Module, Debug)]
pub struct MotionEmbedding {
    pub hidden: Linear,
    /// Starts at zero (weights and bias): the embedding adds nothing until trained.
    pub out: Linear,
}

impl MotionConfig {
    /// `code` is the condition code's `[Cc, h, w]`.
    pub fn init(&self, code: [usize; 3], device: &Device) -> MotionEmbedding {
        let [c, h, w] = code;
        MotionEmbedding {
            hidden: LinearConfig::new(self.cues, self.hidden).init(device),
            out: LinearConfig::new(self.hidden, c * h * w)
                .with_initializer(Initializer::Zeros)
                .init(device),
        }
    }
}

impl MotionEmbedding {
    /// Cues `[B, cues]` → the shift `[B, Cc, h, w]` of a condition code of `code` = `[Cc, h, w]`.
    pub fn forward(&self, cues: Tensor<2>, code: [usize; 3]) -> Tensor<4> {
        let [c, h, w] = code;
        let [b, _] = cues.dims();
        let x = crate::activation::gelu(self.hidden.forward(cues)); // [B, hidden]
        self.out.forward(x).reshape([b, c, h, w]) // [B, Cc, h, w]
    }
}
