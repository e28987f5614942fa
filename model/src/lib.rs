//! drape-model: the generative multi-resolution pyramid cVAE (burn), its losses, training and
//! checkpoints. Generic over the backend; knows nothing of files beyond checkpoints.
//!
//! The networks follow DESIGN.md §2: ConvNeXt blocks ([`block`]), encoders and variational encoders
//! ([`encoder`]), decoders ([`decoder`]), condition encoders and their autoencoders
//! ([`conditions`]), VAE_norm ([`vae_norm`]), upscalers ([`upscaler`]), levels ([`level`]) and the
//! pyramid ([`pyramid`]), all built from the serde [`config`]s in `samples/models/`.

#![deny(unreachable_pub)]

pub mod activation;
pub mod backend;
pub mod block;
pub mod checkpoint;
pub mod conditions;
pub mod config;
pub mod decoder;
pub mod encoder;
pub mod error;
pub mod info;
mod kernels;
pub mod level;
pub mod loss;
pub mod motion;
pub mod noise;
pub mod patch_conv;
pub mod pyramid;
pub mod torch_import;
pub mod train;
pub mod upscaler;
pub mod vae_norm;

#[cfg(test)]
pub(crate) mod test_util;

pub use backend::BackendKind;
pub use config::PyramidConfig;
pub use error::ModelError;
pub use info::{ModelInfo, PartCount};
pub use pyramid::{Conditions, Latents, LevelImages, LevelStep, Pyramid, PyramidOutput, Reconstruction, SampleOptions};

/// burn itself, for callers that build tensors for the model.
pub use burn;
