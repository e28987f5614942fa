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
use crate::kernels::dense_conv;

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

/// The deterministic alternative to a learned upscaler's fill (issue 15's upscaler lever): a
/// push-pull fill of the background of `img` `[B, C, h, w]` outside `mask` `[B, 1, h, w]` — the
/// masked image and mask box-averaged by 2 down to an odd or unit size (where the masked mean
/// fills everything), each coarser fill brought back up bilinearly into the holes of the finer.
/// Garment pixels are kept exactly; a background pixel takes the garment values nearest it, blended
/// smoothly, so the bilinear ×2 that follows sees no step at the mask's edge.
pub fn push_pull_fill(img: Tensor<4>, mask: Tensor<4>) -> Tensor<4> {
    let [b, c, h, w] = img.dims();
    let coarse = if h >= 2 && w >= 2 && h % 2 == 0 && w % 2 == 0 {
        let size = [h / 2, w / 2];
        let sum = crate::pyramid::downscale_mean(img.clone() * mask.clone(), size); // [B, C, h/2, w/2]
        let cover = crate::pyramid::downscale_mean(mask.clone(), size); // [B, 1, h/2, w/2]
        let coarse_mask = cover.clone().greater_elem(0.0).float();
        let mean = sum / cover.clamp_min(1e-12); // masked mean of each 2×2 block
        resize_to(push_pull_fill(mean, coarse_mask), [h, w]) // [B, C, h, w]
    } else {
        let num = (img.clone() * mask.clone()).sum_dim(3).sum_dim(2); // [B, C, 1, 1]
        let den = mask.clone().sum_dim(3).sum_dim(2).clamp_min(1e-12); // [B, 1, 1, 1]
        (num / den).expand([b, c, h, w])
    };
    let background = mask.ones_like() - mask.clone();
    img * mask + coarse * background // [B, C, h, w]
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

/// A dense convolution as the upscalers run it: the crate's direct kernel where it applies (the CPU
/// inference path on a CPU with AVX-512; [`direct_conv_available`]), else burn's `conv2d`. Public for
/// the benchmarks that compare the two.
pub fn conv_forward(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    dense_conv::forward(conv, x)
}

/// Whether this CPU runs the upscalers' direct convolution kernel.
pub fn direct_conv_available() -> bool {
    dense_conv::available()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{device, rand_tensor, to_vec};

    /// Push-pull on a 8×4 image whose garment pixels hold a constant per channel: every pixel
    /// ends with that constant (the fill is an average of garment values); garment pixels are
    /// kept bit for bit when they vary; an empty mask leaves zeros, not NaN.
    #[test]
    fn push_pull_fills_with_the_garment_values() {
        let dev = device();
        let mut m = vec![0.0f32; 32];
        for p in [5usize, 6, 9, 21, 22, 26] {
            m[p] = 1.0;
        }
        let mask = Tensor::<4>::from_data(TensorData::new(m.clone(), [1, 1, 8, 4]), &dev);
        let consts = [0.25f32, -1.5, 3.0];
        let v: Vec<f32> = (0..96)
            .map(|i| if m[i % 32] == 1.0 { consts[i / 32] } else { 99.0 })
            .collect();
        let img = Tensor::<4>::from_data(TensorData::new(v, [1, 3, 8, 4]), &dev);
        let out = to_vec(push_pull_fill(img, mask.clone()));
        for (i, o) in out.iter().enumerate() {
            assert!((o - consts[i / 32]).abs() < 1e-5, "pixel {i}: {o}");
        }
        let img = rand_tensor([1, 3, 8, 4], 4, &dev);
        let (inp, out) = (to_vec(img.clone()), to_vec(push_pull_fill(img, mask.clone())));
        for i in 0..96 {
            if m[i % 32] == 1.0 {
                assert_eq!(out[i], inp[i]);
            }
        }
        let empty = push_pull_fill(rand_tensor([1, 3, 8, 4], 5, &dev), mask.zeros_like());
        assert!(to_vec(empty).iter().all(|x| *x == 0.0));
    }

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
