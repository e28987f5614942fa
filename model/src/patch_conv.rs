//! The encoders' and decoders' patch convolutions in training, as matrix products.
//!
//! The encoder stems (k×k, stride k), their downsamplings (2×2, stride 2) and the decoders'
//! upsamplings (transposed, k×k, stride k) are convolutions whose windows do not overlap: each
//! output pixel (or k×k block of them, transposed) reads one k×k block (one pixel) of the input. On
//! the flex autodiff device burn differentiates them with its generic convolution gradients, which
//! are slow for these shapes (notes/model-perf.md, session 23; one thread, batch 4): a transposed
//! 16 → 8 at 128×64 → 256×128 took 63 ms backward against 4.7 in PyTorch, a 2×2 downsampling 3.7
//! against 0.5, the 4×4 stem 7.7 against 3.3. Written as reshapes, permutes and one matrix product
//! (space-to-depth, the product, depth-to-space) the same convolution differentiates into two
//! products and the inverse permutes.
//!
//! Only on the flex autodiff device (training on the CPU; `DRAPE_KERNELS=burn` keeps burn's ops for
//! comparison), with stride = kernel, no padding or dilation, one group and sizes divisible by the
//! kernel; elsewhere the layer's own `forward` runs.

use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, ConvTranspose2d};
use burn::prelude::*;

/// `conv` (weight `[O, C, k, k]`) on `x [B, C, H, W]` → `[B, O, H/k, W/k]`.
pub fn conv(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let [o, _, k, kw] = conv.weight.dims();
    let patch = k == kw
        && conv.stride == [k, k]
        && conv.dilation == [1, 1]
        && conv.groups == 1
        && matches!(conv.padding, PaddingConfig2d::Valid)
        && h.is_multiple_of(k)
        && w.is_multiple_of(k);
    if !patch || !crate::backend::flex_training(&x) {
        return conv.forward(x);
    }
    let (hk, wk) = (h / k, w / k);
    let cols = x
        .reshape([b, c, hk, k, wk, k])
        .permute([0, 2, 4, 1, 3, 5]) // [B, H/k, W/k, C, k, k]
        .reshape([b * hk * wk, c * k * k]);
    let wm = conv.weight.val().reshape([o, c * k * k]).transpose(); // [C·k·k, O]
    let mut y = cols.matmul(wm); // [B·H/k·W/k, O]
    if let Some(bias) = &conv.bias {
        y = y + bias.val().unsqueeze::<2>(); // + [1, O]
    }
    y.reshape([b, hk, wk, o]).permute([0, 3, 1, 2]) // [B, O, H/k, W/k]
}

/// `conv` (weight `[C, O, k, k]`) on `x [B, C, h, w]` → `[B, O, h·k, w·k]`.
pub fn conv_transpose(conv: &ConvTranspose2d, x: Tensor<4>) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let [_, o, k, kw] = conv.weight.dims();
    let patch = k == kw
        && conv.stride == [k, k]
        && conv.dilation == [1, 1]
        && conv.groups == 1
        && conv.padding == [0, 0]
        && conv.padding_out == [0, 0];
    if !patch || !crate::backend::flex_training(&x) {
        return conv.forward(x);
    }
    let rows = x.permute([0, 2, 3, 1]).reshape([b * h * w, c]); // [B·h·w, C]
    let wm = conv.weight.val().reshape([c, o * k * k]); // [C, O·k·k]
    let y = rows
        .matmul(wm) // [B·h·w, O·k·k]
        .reshape([b, h, w, o, k, k])
        .permute([0, 3, 1, 4, 2, 5]) // [B, O, h, k, w, k]
        .reshape([b, o, h * k, w * k]);
    match &conv.bias {
        Some(bias) => y + bias.val().reshape([1, o, 1, 1]),
        None => y,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::conv::{Conv2dConfig, ConvTranspose2dConfig};
    use burn::tensor::Distribution;

    fn max_abs<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> f32 {
        (a - b).abs().max().into_scalar::<f32>()
    }

    /// `ours` against `theirs` (the layer's own `forward`, which `ours` replaces in training): the
    /// value, and the gradients of the input, the weight and the bias through a loss that weights
    /// every output element differently (so a swapped pixel, tap or channel changes it).
    fn same_value_and_gradients(
        ours: Tensor<4>,
        theirs: Tensor<4>,
        x: &Tensor<4>,
        w: Tensor<4>,
        bias: Tensor<1>,
        at: &str,
    ) {
        assert_eq!(ours.dims(), theirs.dims(), "shape at {at}");
        assert!(max_abs(ours.clone(), theirs.clone()) < 1e-5, "forward differs at {at}");
        let r = ours.random_like(Distribution::Normal(0.0, 1.0));
        let g1 = (ours * r.clone()).sum().backward();
        let g2 = (theirs * r).sum().backward();
        let gx = max_abs(x.grad(&g1).unwrap(), x.grad(&g2).unwrap());
        let gw = max_abs(w.grad(&g1).unwrap(), w.grad(&g2).unwrap());
        let gb = max_abs(bias.grad(&g1).unwrap(), bias.grad(&g2).unwrap());
        assert!(gx < 1e-4, "x gradient differs by {gx} at {at}");
        assert!(gw < 1e-3, "weight gradient differs by {gw} at {at}");
        assert!(gb < 1e-3, "bias gradient differs by {gb} at {at}");
    }

    #[test]
    fn patch_convolutions_equal_burns_value_and_gradients() {
        let dev = Device::flex().autodiff();
        // (batch, in, out, h, w, k): the stems' 4 × 4, the downsamplings' 2 × 2, non-square images,
        // channel counts that differ both ways.
        for (b, ci, co, h, w, k) in [(2, 3, 8, 16, 8, 4), (1, 5, 7, 6, 10, 2), (3, 16, 8, 4, 2, 2)] {
            let conv = Conv2dConfig::new([ci, co], [k, k])
                .with_stride([k, k])
                .with_padding(PaddingConfig2d::Valid)
                .init(&dev);
            let x = Tensor::<4>::random([b, ci, h, w], Distribution::Normal(0.0, 1.0), &dev).require_grad();
            let (wv, bv) = (conv.weight.val(), conv.bias.as_ref().unwrap().val());
            let at = format!("conv {b}x{ci}->{co}x{h}x{w} k{k}");
            same_value_and_gradients(super::conv(&conv, x.clone()), conv.forward(x.clone()), &x, wv, bv, &at);
        }
        // The decoders' first (4 × 4) and later (2 × 2) upsamplings.
        for (b, ci, co, h, w, k) in [(2, 8, 4, 2, 1, 4), (1, 3, 5, 3, 5, 2), (2, 16, 8, 4, 2, 2)] {
            let conv = ConvTranspose2dConfig::new([ci, co], [k, k])
                .with_stride([k, k])
                .init(&dev);
            let x = Tensor::<4>::random([b, ci, h, w], Distribution::Normal(0.0, 1.0), &dev).require_grad();
            let (wv, bv) = (conv.weight.val(), conv.bias.as_ref().unwrap().val());
            let at = format!("transposed {b}x{ci}->{co}x{h}x{w} k{k}");
            let ours = conv_transpose(&conv, x.clone());
            same_value_and_gradients(ours, conv.forward(x.clone()), &x, wv, bv, &at);
        }
    }

    /// Where the matrix form does not hold (overlapping windows, padding, a size the kernel does
    /// not divide) or does not run (inference), the layer's own convolution runs: same values.
    #[test]
    fn other_convolutions_are_burns() {
        let ad = Device::flex().autodiff();
        let overlapping = Conv2dConfig::new([3, 4], [3, 3]).with_stride([2, 2]).init(&ad);
        let x = Tensor::<4>::random([1, 3, 9, 7], Distribution::Normal(0.0, 1.0), &ad);
        assert!(max_abs(conv(&overlapping, x.clone()), overlapping.forward(x.clone())) == 0.0);
        let patch = Conv2dConfig::new([3, 4], [2, 2])
            .with_stride([2, 2])
            .with_padding(PaddingConfig2d::Valid)
            .init(&ad);
        // 9 × 7 is not a whole number of 2 × 2 patches: burn's convolution drops the last row and
        // column, and so must this.
        assert_eq!(conv(&patch, x.clone()).dims(), patch.forward(x).dims());
        let padded = ConvTranspose2dConfig::new([3, 4], [2, 2])
            .with_stride([2, 2])
            .with_padding([1, 1])
            .init(&ad);
        let x = Tensor::<4>::random([1, 3, 5, 4], Distribution::Normal(0.0, 1.0), &ad);
        assert!(max_abs(conv_transpose(&padded, x.clone()), padded.forward(x)) == 0.0);
    }
}
