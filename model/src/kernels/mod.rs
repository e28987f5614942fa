//! The hand-written CPU kernels behind the layers (crate-private): the direct dense convolution
//! ([`dense_conv`]) the upscalers use, the fused ConvNeXt block ([`fused_block`]) and training's
//! convolutions with their own backward node ([`conv_grad`]). The layers
//! (`block`, `upscaler`) decide when a kernel applies and fall back to burn's ops otherwise, so
//! nothing outside the crate depends on a kernel's existence; the kernels know nothing of the
//! layers (they take plain weights), which keeps the imports one way: layers → kernels.

pub(crate) mod conv_grad;
pub(crate) mod dense_conv;
pub(crate) mod fused_block;
pub(crate) mod norm_grad;
