//! The ConvNeXt block (depthwise k×k conv, LayerNorm, Linear 4×, GELU, Linear, layer scale, residual)
//! and the channel LayerNorm on NCHW images both encoders and decoders use.

use crate::activation::gelu;
use crate::kernels::fused_block::{self, BlockParams, BlockWeights, floats, floats_or_zeros};
use crate::kernels::norm_grad::{self, Layout};
use crate::kernels::{conv_grad, dense_conv};
use burn::module::Param;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::prelude::*;

/// LayerNorm epsilon of every norm in the networks (as ConvNeXt).
pub const LN_EPS: f64 = 1e-6;

/// LayerNorm over the channel axis of a `[B, C, H, W]` image.
#[derive(Module, Debug)]
pub struct LayerNorm2d {
    pub norm: LayerNorm,
}

#[derive(Clone, Debug)]
pub struct LayerNorm2dConfig {
    pub channels: usize,
}

impl LayerNorm2dConfig {
    pub fn new(channels: usize) -> Self {
        Self { channels }
    }
    pub fn init(&self, device: &Device) -> LayerNorm2d {
        LayerNorm2d {
            norm: LayerNormConfig::new(self.channels).with_epsilon(LN_EPS).init(device),
        }
    }
}

impl LayerNorm2d {
    /// `[B, C, H, W]` → `[B, C, H, W]`; without permutes on the CPU inference path
    /// (the crate's fused kernels).
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        if fused_block::channel_norm_applies(&x) {
            return fused_block::channel_norm(&self.norm, LN_EPS as f32, x);
        }
        // Training on the CPU: one node (the crate's), no permutes.
        norm_grad::channel_norm(&self.norm, LN_EPS as f32, &x, Layout::Nchw).unwrap_or_else(|| self.forward_ops(x))
    }

    /// The norm as burn's ops (the GPU, burn's autodiff elsewhere, and the fast paths' reference).
    pub fn forward_ops(&self, x: Tensor<4>) -> Tensor<4> {
        let x = x.permute([0, 2, 3, 1]); // [B, H, W, C]
        let x = self.norm.forward(x); // [B, H, W, C]
        x.permute([0, 3, 1, 2]) // [B, C, H, W]
    }
}

#[derive(Clone, Debug)]
pub struct ConvNextBlockConfig {
    pub channels: usize,
    pub kernel: usize,
    pub layer_scale: f64,
}

impl ConvNextBlockConfig {
    pub fn new(channels: usize, kernel: usize) -> Self {
        Self {
            channels,
            kernel,
            layer_scale: 1e-6,
        }
    }

    pub fn with_layer_scale(mut self, layer_scale: f64) -> Self {
        self.layer_scale = layer_scale;
        self
    }

    pub fn init(&self, device: &Device) -> ConvNextBlock {
        let c = self.channels;
        let k = self.kernel;
        ConvNextBlock {
            dwconv: Conv2dConfig::new([c, c], [k, k])
                .with_groups(c)
                .with_padding(PaddingConfig2d::Same)
                .init(device),
            norm: LayerNormConfig::new(c).with_epsilon(LN_EPS).init(device),
            pwconv1: LinearConfig::new(c, 4 * c).init(device),
            pwconv2: LinearConfig::new(4 * c, c).init(device),
            layer_scale: Param::from_tensor(Tensor::full([c, 1, 1], self.layer_scale, device)),
        }
    }
}

/// One ConvNeXt block; keeps `[B, C, H, W]`.
#[derive(Module, Debug)]
pub struct ConvNextBlock {
    /// Depthwise k×k conv, `same` padding.
    pub dwconv: Conv2d,
    pub norm: LayerNorm,
    /// Linear C → 4C (a 1×1 conv on channels-last).
    pub pwconv1: Linear,
    /// Linear 4C → C.
    pub pwconv2: Linear,
    /// Per-channel scale of the residual branch, `[C, 1, 1]`.
    pub layer_scale: Param<Tensor<3>>,
}

impl ConvNextBlock {
    /// `[B, C, H, W]` → `[B, C, H, W]`; in one fused pass on the CPU inference path
    /// (the crate's fused kernel), else as burn's ops ([`Self::forward_ops`]).
    pub fn forward(&self, input: Tensor<4>) -> Tensor<4> {
        if fused_block::applies(&self.dwconv, &input)
            && let Some(isa) = fused_block::Isa::selected()
        {
            return fused_block::forward(isa, &self.fused_weights(isa.mr()), input);
        }
        self.forward_ops(input)
    }

    /// The weights as the fused kernel takes them, packed for a microkernel of `mr` output rows.
    fn fused_weights(&self, mr: usize) -> BlockWeights {
        let [c, _, k, _] = self.dwconv.weight.dims();
        let [t, _, l, _] = dense_conv::padding(&self.dwconv.padding, [k, k]);
        BlockWeights::pack(
            BlockParams {
                c,
                k,
                pad: [t, l],
                dw: floats(self.dwconv.weight.val()),
                dw_bias: floats_or_zeros(self.dwconv.bias.as_ref(), c),
                gamma: floats(self.norm.gamma.val()),
                beta: floats_or_zeros(self.norm.beta.as_ref(), c),
                eps: LN_EPS as f32,
                w1: floats(self.pwconv1.weight.val()),
                b1: floats_or_zeros(self.pwconv1.bias.as_ref(), 4 * c),
                w2: floats(self.pwconv2.weight.val()),
                b2: floats_or_zeros(self.pwconv2.bias.as_ref(), c),
                scale: floats(self.layer_scale.val()),
            },
            mr,
        )
    }

    /// The block op by op on burn (training, the GPU, and the fused kernel's reference).
    pub fn forward_ops(&self, input: Tensor<4>) -> Tensor<4> {
        let x = conv_grad::forward(&self.dwconv, &input).unwrap_or_else(|| self.dwconv.forward(input.clone())); // [B, C, H, W]
        // [B, H, W, C]; in training on the CPU one node (the crate's) that writes channels-last.
        let x = norm_grad::channel_norm(&self.norm, LN_EPS as f32, &x, Layout::Nhwc)
            .unwrap_or_else(|| self.norm.forward(x.permute([0, 2, 3, 1])));
        let x = self.pwconv1.forward(x); // [B, H, W, 4C]
        let x = gelu(x); // [B, H, W, 4C]
        let x = self.pwconv2.forward(x); // [B, H, W, C]
        let x = x.permute([0, 3, 1, 2]); // [B, C, H, W]
        let scale = self.layer_scale.val().unsqueeze::<4>(); // [1, C, 1, 1]
        input + x * scale // [B, C, H, W]
    }
}

/// A run of blocks at one width.
#[derive(Module, Debug)]
pub struct BlockStack {
    pub blocks: Vec<ConvNextBlock>,
    pub channels: usize,
}

impl BlockStack {
    pub fn new(channels: usize, kernel: usize, count: usize, layer_scale: f64, device: &Device) -> Self {
        let cfg = ConvNextBlockConfig::new(channels, kernel).with_layer_scale(layer_scale);
        Self {
            blocks: (0..count).map(|_| cfg.init(device)).collect(),
            channels,
        }
    }

    pub fn channels(&self) -> usize {
        self.channels
    }

    pub fn forward(&self, mut x: Tensor<4>) -> Tensor<4> {
        for block in &self.blocks {
            x = block.forward(x); // [B, C, H, W]
        }
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{device, rand_tensor, to_vec};

    #[test]
    fn block_keeps_shape_and_is_near_identity_at_init() {
        let dev = device();
        let block = ConvNextBlockConfig::new(8, 7).init(&dev);
        let x = rand_tensor([2, 8, 16, 8], 1, &dev);
        let y = block.forward(x.clone());
        assert_eq!(y.dims(), [2, 8, 16, 8]);
        // layer scale 1e-6: the residual dominates.
        let d = (y - x).abs().max().into_scalar::<f32>();
        assert!(d < 1e-3, "{d}");
    }

    /// Finite-difference check of the block's gradients (input and a pointwise weight) on the
    /// autodiff device: loss = Σ r ⊙ block(x) for a fixed random r.
    #[test]
    fn block_gradients_match_finite_differences() {
        let dev = device().autodiff();
        let (c, k) = (4, 3);
        let block = ConvNextBlockConfig::new(c, k).with_layer_scale(1.0).init(&dev);
        let x = rand_tensor([1, c, 5, 4], 11, &dev).require_grad();
        let r = rand_tensor([1, c, 5, 4], 12, &dev);
        let loss = |b: &ConvNextBlock, x: Tensor<4>| (b.forward(x) * r.clone()).sum();
        let l = loss(&block, x.clone());
        let grads = l.backward();
        let gx = to_vec(x.grad(&grads).expect("input grad"));
        let gw = to_vec(block.pwconv1.weight.val().grad(&grads).expect("weight grad"));
        let f64_loss = |b: &ConvNextBlock, x: Tensor<4>| loss(b, x).into_scalar::<f32>() as f64;
        let eps = 1e-2f32;
        let xv = to_vec(x.clone().detach());
        let mut worst = 0.0f64;
        for idx in [0usize, 7, 19, 33, 50, 79] {
            let shifted = |d: f32| {
                let mut v = xv.clone();
                v[idx] += d;
                Tensor::<4>::from_data(TensorData::new(v, [1, c, 5, 4]), &dev)
            };
            let fd = (f64_loss(&block, shifted(eps)) - f64_loss(&block, shifted(-eps))) / (2.0 * eps as f64);
            let rel = (fd - gx[idx] as f64).abs() / (fd.abs().max(gx[idx].abs() as f64).max(1e-2));
            worst = worst.max(rel);
        }
        let wv = to_vec(block.pwconv1.weight.val().detach());
        for idx in [0usize, 5, 17, 40, 63] {
            let with = |d: f32| {
                let mut v = wv.clone();
                v[idx] += d;
                let mut b = block.clone();
                let t = Tensor::<2>::from_data(TensorData::new(v, [c, 4 * c]), &dev);
                b.pwconv1.weight = b.pwconv1.weight.map(|_| t);
                b
            };
            let fd = (f64_loss(&with(eps), x.clone()) - f64_loss(&with(-eps), x.clone())) / (2.0 * eps as f64);
            let rel = (fd - gw[idx] as f64).abs() / (fd.abs().max(gw[idx].abs() as f64).max(1e-2));
            worst = worst.max(rel);
        }
        assert!(worst < 2e-2, "worst relative gradient error {worst}");
    }

    /// The block against a direct per-pixel evaluation of its definition (analytic reference).
    #[test]
    fn block_matches_a_direct_evaluation() {
        let dev = device();
        let (c, k, h, w) = (3, 3, 5, 4);
        let block = ConvNextBlockConfig::new(c, k).with_layer_scale(0.5).init(&dev);
        let x = rand_tensor([1, c, h, w], 7, &dev);
        let y = to_vec(block.forward(x.clone()));
        let xv = to_vec(x);
        let dw = to_vec(block.dwconv.weight.val()); // [C, 1, k, k]
        let dwb = to_vec(block.dwconv.bias.as_ref().unwrap().val());
        let g = to_vec(block.norm.gamma.val());
        let b = to_vec(block.norm.beta.as_ref().unwrap().val());
        let w1 = to_vec(block.pwconv1.weight.val()); // [C, 4C]
        let b1 = to_vec(block.pwconv1.bias.as_ref().unwrap().val());
        let w2 = to_vec(block.pwconv2.weight.val()); // [4C, C]
        let b2 = to_vec(block.pwconv2.bias.as_ref().unwrap().val());
        let at = |ch: usize, i: isize, j: isize| -> f64 {
            if i < 0 || j < 0 || i >= h as isize || j >= w as isize {
                0.0
            } else {
                xv[ch * h * w + i as usize * w + j as usize] as f64
            }
        };
        let erf = |x: f64| -> f64 {
            // erf from the Numerical Recipes erfc approximation (fractional error < 1.2e-7).
            let t = 1.0 / (1.0 + 0.5 * x.abs());
            // Horner form, c0 + t·(c1 + t·(…)): a nested literal expression makes rustfmt take minutes.
            const C: [f64; 10] = [
                -1.26551223,
                1.00002368,
                0.37409196,
                0.09678418,
                -0.18628806,
                0.27886807,
                -1.13520398,
                1.48851587,
                -0.82215223,
                0.17087277,
            ];
            let poly = C.iter().rev().fold(0.0, |acc, &c| c + t * acc);
            let y = 1.0 - t * (-x * x + poly).exp();
            if x >= 0.0 { y } else { -y }
        };
        for i in 0..h {
            for j in 0..w {
                let mut v = vec![0.0f64; c];
                for (ch, vc) in v.iter_mut().enumerate() {
                    let mut s = dwb[ch] as f64;
                    for di in 0..k {
                        for dj in 0..k {
                            let ii = i as isize + di as isize - (k / 2) as isize;
                            let jj = j as isize + dj as isize - (k / 2) as isize;
                            s += dw[ch * k * k + di * k + dj] as f64 * at(ch, ii, jj);
                        }
                    }
                    *vc = s;
                }
                let mean = v.iter().sum::<f64>() / c as f64;
                let var = v.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / c as f64;
                let n: Vec<f64> = (0..c)
                    .map(|ch| (v[ch] - mean) / (var + LN_EPS).sqrt() * g[ch] as f64 + b[ch] as f64)
                    .collect();
                let hid: Vec<f64> = (0..4 * c)
                    .map(|o| {
                        let s: f64 = (0..c).map(|ci| n[ci] * w1[ci * 4 * c + o] as f64).sum::<f64>() + b1[o] as f64;
                        0.5 * s * (1.0 + erf(s / std::f64::consts::SQRT_2))
                    })
                    .collect();
                for ch in 0..c {
                    let s: f64 = (0..4 * c).map(|o| hid[o] * w2[o * c + ch] as f64).sum::<f64>() + b2[ch] as f64;
                    let expect = at(ch, i as isize, j as isize) + 0.5 * s;
                    let got = y[ch * h * w + i * w + j] as f64;
                    assert!(
                        (got - expect).abs() < 1e-4,
                        "pixel ({i},{j}) ch {ch}: {got} vs {expect}"
                    );
                }
            }
        }
    }
}

#[cfg(test)]
mod fused_tests {
    //! The fused kernels, on every instruction set this CPU has, against the layers' burn ops, an
    //! independent implementation.
    use super::*;
    use crate::kernels::fused_block::{
        ColumnNorm, Isa, applies, channel_norm, channel_norm_applies, driver, tile_pixels,
    };
    use crate::test_util::{device, rand_tensor, to_vec};

    /// The instruction sets of the fused kernels this CPU runs, by name.
    fn isas() -> Vec<(&'static str, Isa)> {
        #[allow(unused_mut)]
        let mut v = Vec::new();
        #[cfg(target_arch = "x86_64")]
        {
            v.extend(Isa::avx512().map(|i| ("avx512", i)));
            v.extend(Isa::avx2().map(|i| ("avx2", i)));
        }
        v
    }

    /// The fused kernel against the block's burn ops on every set this CPU has, with tasks of `tile`
    /// pixels (the default where `None`). Only for tests ignored where the build machine had none.
    fn check(c: usize, k: usize, dims: [usize; 4], tile: Option<usize>) {
        let isas = isas();
        assert!(
            !isas.is_empty(),
            "the build machine had a fused path; this one has none"
        );
        let dev = device();
        let mut block = ConvNextBlockConfig::new(c, k).with_layer_scale(0.7).init(&dev);
        // Non-trivial LayerNorm parameters, so that gamma and beta are exercised.
        block.norm.gamma = burn::module::Param::from_tensor(rand_tensor([c], 11, &dev) + 1.0);
        block.norm.beta = Some(burn::module::Param::from_tensor(rand_tensor([c], 12, &dev)));
        let x = rand_tensor(dims, 5, &dev) * 2.0 + 0.3;
        let want = to_vec(block.forward_ops(x.clone()));
        let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let input = to_vec(x);
        for (name, isa) in isas {
            let weights = block.fused_weights(isa.mr());
            let got = driver::forward(isa, &weights, &input, dims, tile.unwrap_or(tile_pixels(c)));
            assert_eq!(got.len(), want.len());
            let worst = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(
                worst <= 1e-5 * scale.max(1.0),
                "{name} C{c} k{k} {dims:?} tile {tile:?}: max diff {worst}"
            );
        }
    }

    #[test]
    #[cfg_attr(
        not(any(host_avx512, host_avx2)),
        ignore = "needs AVX-512F or AVX2 + FMA, the fused block's paths"
    )]
    fn matches_burns_ops_on_every_instruction_set() {
        check(8, 7, [1, 8, 16, 8], None);
        check(32, 7, [2, 32, 12, 20], None); // batch 2, a tile shorter than the default
        check(16, 3, [1, 16, 5, 9], None); // k3
    }

    #[test]
    #[cfg_attr(
        not(any(host_avx512, host_avx2)),
        ignore = "needs AVX-512F or AVX2 + FMA, the fused block's paths"
    )]
    fn covers_partial_panels_tiles_and_rows() {
        // 12 channels: a partial last panel of the second layer (12 = 8 + 4 and 6 + 6 + 0: AVX2's
        // panels are full, so 10 channels too, 6 + 4); tiles of 32 and 64 pixels that start mid-row
        // and end in a partial column block (7·13 = 91 pixels); rows of 70 pixels, wider than one
        // run of depthwise taps (64).
        check(12, 7, [1, 12, 7, 13], Some(32));
        check(12, 7, [2, 12, 7, 13], Some(64));
        check(10, 5, [1, 10, 3, 70], Some(96));
        check(4, 7, [1, 4, 3, 2], Some(32)); // image smaller than the kernel: every tap clipped
    }

    /// `forward` takes the fused path exactly where `applies` says, and is burn's ops elsewhere.
    #[test]
    fn forward_is_the_fused_kernel_where_it_applies_and_burns_ops_elsewhere() {
        let dev = device();
        let block = ConvNextBlockConfig::new(8, 7).with_layer_scale(0.7).init(&dev);
        let x = rand_tensor([1, 8, 9, 6], 5, &dev);
        let ops = to_vec(block.forward_ops(x.clone()));
        let got = to_vec(block.forward(x.clone()));
        match Isa::selected() {
            Some(isa) => {
                assert!(applies(&block.dwconv, &x));
                let weights = block.fused_weights(isa.mr());
                let fused = driver::forward(isa, &weights, &to_vec(x), [1, 8, 9, 6], tile_pixels(8));
                assert_eq!(got, fused, "forward() is the selected set's fused kernel");
            }
            None => {
                assert!(!applies(&block.dwconv, &x));
                assert_eq!(got, ops, "without a kernel, forward() is burn's ops");
            }
        }
    }

    #[test]
    fn channel_norm_matches_burns_layer_norm_2d_on_every_instruction_set() {
        let dev = device();
        for dims in [[2, 12, 5, 9], [1, 3, 40, 17]] {
            let c = dims[1];
            let mut ln = LayerNorm2dConfig::new(c).init(&dev);
            ln.norm.gamma = burn::module::Param::from_tensor(rand_tensor([c], 3, &dev) + 1.0);
            ln.norm.beta = Some(burn::module::Param::from_tensor(rand_tensor([c], 4, &dev)));
            let x = rand_tensor(dims, 8, &dev) * 3.0 + 1.0;
            let want = to_vec(ln.forward_ops(x.clone()));
            let (gamma, beta) = (
                to_vec(ln.norm.gamma.val()),
                to_vec(ln.norm.beta.as_ref().unwrap().val()),
            );
            let cn = ColumnNorm {
                gamma: &gamma,
                beta: &beta,
                eps: LN_EPS as f32,
            };
            let mut paths: Vec<(&str, Vec<f32>)> = isas()
                .into_iter()
                .map(|(name, isa)| {
                    let mut v = to_vec(x.clone());
                    driver::channel_norm(isa, &cn, &mut v, dims[0], dims[2] * dims[3]);
                    (name, v)
                })
                .collect();
            // What LayerNorm2d::forward runs on this machine: the selected set's kernel, or burn's.
            let selected = to_vec(ln.forward(x.clone()));
            if !channel_norm_applies(&x) {
                assert_eq!(selected, want, "without a kernel, forward() is burn's ops");
            } else {
                paths.push(("channel_norm", to_vec(channel_norm(&ln.norm, LN_EPS as f32, x))));
            }
            for (name, got) in paths {
                let worst = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
                assert!(worst < 1e-5, "{name} {dims:?}: max diff {worst}");
            }
        }
    }

    #[test]
    fn autodiff_keeps_burns_path() {
        let dev = device().autodiff();
        let block = ConvNextBlockConfig::new(4, 3).with_layer_scale(0.5).init(&dev);
        let x = rand_tensor([1, 4, 6, 5], 3, &dev).require_grad();
        assert!(!applies(&block.dwconv, &x));
        let grads = block.forward(x.clone()).sum().backward();
        assert!(x.grad(&grads).is_some(), "the input must keep its gradient");
    }
}
