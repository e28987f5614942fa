//! The hand-written CPU kernels behind the layers (crate-private): the direct dense convolution
//! ([`dense_conv`]) the upscalers use and the fused ConvNeXt block ([`fused_block`]). The layers
//! (`block`, `upscaler`) decide when a kernel applies and fall back to burn's ops otherwise, so
//! nothing outside the crate depends on a kernel's existence; the kernels know nothing of the
//! layers (they take plain weights), which keeps the imports one way: layers → kernels.

pub(crate) mod dense_conv;
pub(crate) mod fused_block;
