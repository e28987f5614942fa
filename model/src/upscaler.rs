//! The upscaler between levels: 5 convs (paper: 256, 128, 64, 32, 3 channels; ReLU + BatchNorm, tanh
//! last) that fill only the background, `out = img + net(img)·(1 − mask)`, then bilinear ×2 and the
//! next level's mask (the resize is done by the pyramid, `resize_to`).

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::relu;
use burn::tensor::module::interpolate;
use burn::tensor::ops::{InterpolateMode, InterpolateOptions};

use crate::config::UpscalerConfig;
use crate::dense_conv;

#[derive(Module, Debug)]
pub struct Upscaler {
    /// Hidden convs, each followed by ReLU then BatchNorm.
    pub convs: Vec<Conv2d>,
    pub norms: Vec<BatchNorm>,
    /// Last conv back to 3 channels, then tanh.
    pub out: Conv2d,
}

impl UpscalerConfig {
    pub fn init(&self, device: &Device) -> Upscaler {
        let k = self.kernel;
        let mut convs = Vec::new();
        let mut norms = Vec::new();
        let mut cin = 3;
        for &c in &self.channels {
            convs.push(
                Conv2dConfig::new([cin, c], [k, k])
                    .with_padding(PaddingConfig2d::Same)
                    .init(device),
            );
            norms.push(BatchNormConfig::new(c).init(device));
            cin = c;
        }
        let out = Conv2dConfig::new([cin, 3], [k, k])
            .with_padding(PaddingConfig2d::Same)
            .init(device);
        Upscaler { convs, norms, out }
    }
}

impl Upscaler {
    /// BatchNorm running statistics (counted by `num_params`, but state rather than parameters).
    pub fn running_stat_count(&self) -> usize {
        self.norms.iter().map(|n| 2 * n.gamma.lazy_shape().dims::<1>()[0]).sum()
    }

    /// Fills the background of `img` `[B, 3, h, w]` outside `mask` `[B, 1, h, w]`; keeps the
    /// garment pixels exactly.
    pub fn fill(&self, img: Tensor<4>, mask: Tensor<4>) -> Tensor<4> {
        let mut x = img.clone();
        for (conv, norm) in self.convs.iter().zip(&self.norms) {
            x = norm.forward(relu(dense_conv::forward(conv, x))); // [B, Ci, h, w]
        }
        let x = crate::activation::tanh(dense_conv::forward(&self.out, x)); // [B, 3, h, w]
        let background = mask.ones_like() - mask; // [B, 1, h, w]
        img + x * background // [B, 3, h, w]
    }
}

/// Bilinear resize (half-pixel centres, as torchvision's `Resize`) of `[B, C, h, w]` to `[H, W]`.
pub fn resize_to(x: Tensor<4>, size: [usize; 2]) -> Tensor<4> {
    if x.dims()[2..] == size {
        return x;
    }
    let options = InterpolateOptions::new(InterpolateMode::Bilinear)
        .with_align_corners(false)
        .with_output_size(size);
    interpolate(x, options) // [B, C, H, W]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{device, rand_tensor, to_vec};

    #[test]
    fn fill_keeps_garment_pixels() {
        let dev = device();
        let up = UpscalerConfig {
            kernel: 3,
            channels: vec![8, 4],
        }
        .init(&dev);
        let img = rand_tensor([1, 3, 8, 4], 2, &dev);
        let mut m = vec![0.0f32; 32];
        for v in m.iter_mut().take(16) {
            *v = 1.0;
        }
        let mask = Tensor::<4>::from_data(TensorData::new(m.clone(), [1, 1, 8, 4]), &dev);
        let out = to_vec(up.fill(img.clone(), mask));
        let inp = to_vec(img);
        for c in 0..3 {
            for p in 0..32 {
                if m[p] == 1.0 {
                    assert_eq!(out[c * 32 + p], inp[c * 32 + p]);
                }
            }
        }
        assert!(out.iter().zip(&inp).any(|(a, b)| a != b), "background must change");
    }

    #[test]
    fn bilinear_resize_of_a_constant_is_constant() {
        let dev = device();
        let x = Tensor::<4>::full([1, 3, 4, 2], 0.25, &dev);
        let y = resize_to(x, [8, 4]);
        assert_eq!(y.dims(), [1, 3, 8, 4]);
        for v in to_vec(y) {
            assert!((v - 0.25).abs() < 1e-6);
        }
    }
}
