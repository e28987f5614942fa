//! Dense stride-1 convolution for inference on the CPU backend.
//!
//! Why (notes/model-perf.md, "Where the upscaler's time goes"): the upscalers' dense k5/k3 convs are
//! 87 % of a frame's FLOPs, and burn-flex's conv2d (im2col per 512-pixel tile, one single-threaded
//! `gemm` call each) runs them at about half of PyTorch's speed. A direct convolution ([`direct`])
//! with our own microkernel runs them at PyTorch's speed on CPUs with AVX-512 ([`avx512`]), and at
//! 2-3× burn's on CPUs with AVX2 + FMA ([`avx2`]; the small config's level-1 upscaler 5.8-10.3 against
//! 17.2-22.9 ms, notes/model-perf.md).
//!
//! Only the plain case takes this path: the flex device without autodiff, f32, groups, stride and
//! dilation 1, a CPU with AVX-512 or AVX2 + FMA. Everything else (training, ndarray, wgpu, other CPUs) goes to
//! burn's `conv2d`, so gradients and the GPU path are burn's own. (An im2col over bands of rows with
//! one multi-threaded `gemm` call per band was tried for the other CPUs and lost to burn: 2.1 vs
//! 1.9 s on the 256-level upscaler, notes/model-perf.md.)

use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::prelude::*;

use crate::backend::flex_inference;

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512;
#[cfg(target_arch = "x86_64")]
pub(crate) mod direct;

/// The geometry of one convolution (NCHW input, OIHW weights).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct ConvShape {
    pub(crate) batch: usize,
    pub(crate) cin: usize,
    pub(crate) h: usize,
    pub(crate) w: usize,
    pub(crate) cout: usize,
    pub(crate) kh: usize,
    pub(crate) kw: usize,
    /// Zero padding: top, bottom, left, right.
    pub(crate) pad: [usize; 4],
}

impl ConvShape {
    /// The geometry of input `[B, Cin, H, W]` ⋆ weight `[Cout, Cin, kh, kw]` with `pad` (top,
    /// bottom, left, right).
    pub(crate) fn of([batch, cin, h, w]: [usize; 4], [cout, _, kh, kw]: [usize; 4], pad: [usize; 4]) -> Self {
        ConvShape {
            batch,
            cin,
            h,
            w,
            cout,
            kh,
            kw,
            pad,
        }
    }

    /// Output height and width.
    pub(crate) fn out_hw(&self) -> [usize; 2] {
        let [t, b, l, r] = self.pad;
        [self.h + t + b + 1 - self.kh, self.w + l + r + 1 - self.kw]
    }
}

/// Whether this CPU runs the direct kernel (AVX-512, or AVX2 + FMA; `backend::kernel_path`).
pub(crate) fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    return avx512::available() || avx2::available();
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// A microkernel: `(a, offsets, b, c, c_rs, lanes, cols, init)`, see `direct::conv2d`.
pub(crate) type Kernel = unsafe fn(&[f32], &[u32], *const f32, *mut f32, usize, usize, usize, Option<&[f32]>);

/// A raw output pointer that threads write disjoint tiles through.
#[derive(Clone, Copy)]
pub(crate) struct Out(pub(crate) *mut f32);
// SAFETY: every task writes only the output rows of its own row group.
unsafe impl Send for Out {}
unsafe impl Sync for Out {}

impl Out {
    /// The pointer `offset` floats on. (A method, so that closures capture the whole `Out`, which is
    /// `Send`, rather than its raw-pointer field, which is not.)
    ///
    /// # Safety
    /// As `pointer::add`.
    pub(crate) unsafe fn at(self, offset: usize) -> *mut f32 {
        unsafe { self.0.add(offset) }
    }
}

/// `conv.forward(x)`, on the direct kernel where it applies (see the module docs); in training,
/// through `conv_grad`'s backward node where that applies.
pub(crate) fn forward(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let plain = conv.groups == 1 && conv.stride == [1, 1] && conv.dilation == [1, 1];
    if !(plain && flex_inference(&x) && available()) {
        // Training on the CPU: conv_grad's node (this kernel's value, its own backward), else burn's.
        return super::conv_grad::forward(conv, &x).unwrap_or_else(|| conv.forward(x));
    }
    let device = x.device();
    let [_, _, kh, kw] = conv.weight.dims();
    let shape = ConvShape::of(x.dims(), conv.weight.dims(), padding(&conv.padding, [kh, kw]));
    let x = floats(x); // [B, Cin, H, W]
    let weight = floats(conv.weight.val()); // [Cout, Cin, kh, kw]
    let bias = conv.bias.as_ref().map(|b| floats(b.val())); // [Cout]
    let y = conv2d_f32(&x, &weight, bias.as_deref(), &shape);
    let [ho, wo] = shape.out_hw();
    Tensor::from_data(TensorData::new(y, [shape.batch, shape.cout, ho, wo]), &device)
}

/// Top, bottom, left, right padding of a stride-1 conv, as burn's `PaddingConfig2d` gives it (`Same`
/// puts the odd pixel of an even kernel at the end).
pub(crate) fn padding(config: &PaddingConfig2d, [kh, kw]: [usize; 2]) -> [usize; 4] {
    match *config {
        PaddingConfig2d::Same => [(kh - 1) / 2, kh / 2, (kw - 1) / 2, kw / 2],
        PaddingConfig2d::Valid => [0; 4],
        PaddingConfig2d::Explicit(top, left, bottom, right) => [top, bottom, left, right],
    }
}

fn floats<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec::<f32>().expect("checked f32 above")
}

/// The convolution on plain slices: `x` `[B, Cin, H, W]`, `weight` `[Cout, Cin, kh, kw]`, `bias`
/// `[Cout]`; returns `[B, Cout, Ho, Wo]`. Panics unless [`available`].
pub(crate) fn conv2d_f32(x: &[f32], weight: &[f32], bias: Option<&[f32]>, s: &ConvShape) -> Vec<f32> {
    #[cfg(target_arch = "x86_64")]
    return if avx512::available() {
        avx512::conv2d(x, weight, bias, s)
    } else {
        avx2::conv2d(x, weight, bias, s)
    };
    #[cfg(not(target_arch = "x86_64"))]
    panic!("no direct conv kernel for this CPU ({x:?}, {weight:?}, {bias:?}, {s:?})");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{device, rand_tensor, to_vec};
    use burn::nn::conv::Conv2dConfig;

    /// The kernel against burn's own conv2d, an independent implementation.
    fn check(cin: usize, cout: usize, k: [usize; 2], pad: PaddingConfig2d, x: [usize; 4]) {
        let dev = device();
        let conv = Conv2dConfig::new([cin, cout], k).with_padding(pad).init(&dev);
        let input = rand_tensor(x, 7, &dev);
        let want = to_vec(conv.forward(input.clone()));
        let got = to_vec(forward(&conv, input.clone()));
        assert_eq!(got.len(), want.len());
        assert!(available(), "the kernel's path cannot run on this CPU");
        let worst = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(worst < 1e-5, "{cin}->{cout} k{k:?} {x:?}: max diff {worst}");
        check_avx2(&conv, input, &want);
    }

    /// The AVX2 microkernel on the same case, wherever the CPU has AVX2 + FMA (an AVX-512 machine
    /// runs the AVX-512 one in `forward`, so this calls the AVX2 driver directly).
    #[cfg(target_arch = "x86_64")]
    fn check_avx2(conv: &Conv2d, input: Tensor<4>, want: &[f32]) {
        // Every x86-64 CPU with AVX-512F has AVX2 + FMA too, so the tests that get here (ignored
        // without either) can run the AVX2 kernel.
        assert!(
            is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
            "no AVX2 + FMA on this CPU: its kernel cannot run here"
        );
        let x = input.dims();
        let [cout, cin, kh, kw] = conv.weight.dims();
        let s = ConvShape::of(x, conv.weight.dims(), padding(&conv.padding, [kh, kw]));
        let input = floats(input);
        let weight = floats(conv.weight.val());
        let bias = conv.bias.as_ref().map(|b| floats(b.val()));
        // SAFETY: avx2 and fma checked above; the kernel keeps the driver's contract.
        let got =
            unsafe { direct::conv2d::<{ avx2::MR }, { avx2::NR }>(&input, &weight, bias.as_deref(), &s, avx2::kernel) };
        assert_eq!(got.len(), want.len());
        let worst = got.iter().zip(want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(
            worst < 1e-5,
            "avx2 {cin}->{cout} k{:?} {x:?}: max diff {worst}",
            [kh, kw]
        );
    }

    #[cfg(not(target_arch = "x86_64"))]
    fn check_avx2(_: &Conv2d, _: Tensor<4>, _: &[f32]) {}

    #[test]
    #[cfg_attr(
        not(any(host_avx512, host_avx2)),
        ignore = "needs AVX-512F or AVX2 + FMA, the kernel's paths"
    )]
    fn matches_burn_conv2d_with_same_padding() {
        check(3, 16, [5, 5], PaddingConfig2d::Same, [1, 3, 12, 9]);
        check(16, 8, [3, 3], PaddingConfig2d::Same, [2, 16, 10, 7]);
        check(32, 3, [5, 5], PaddingConfig2d::Same, [1, 32, 16, 8]); // the upscalers' last conv
    }

    #[test]
    #[cfg_attr(
        not(any(host_avx512, host_avx2)),
        ignore = "needs AVX-512F or AVX2 + FMA, the kernel's paths"
    )]
    fn covers_partial_blocks_tiles_and_row_groups() {
        // Two channel blocks (40 = 32 + 8), a partial last weight panel (19 = 2·8 + 3), rows wider
        // than a tile with a partial last tile (45 = 32 + 13), a partial last row group (9 = 2·4 + 1).
        check(40, 19, [5, 5], PaddingConfig2d::Same, [2, 40, 9, 45]);
        check(4, 5, [3, 3], PaddingConfig2d::Same, [1, 4, 1, 70]); // one row, three tiles
    }

    #[test]
    #[cfg_attr(
        not(any(host_avx512, host_avx2)),
        ignore = "needs AVX-512F or AVX2 + FMA, the kernel's paths"
    )]
    fn handles_valid_asymmetric_and_wide_padding() {
        check(3, 4, [3, 5], PaddingConfig2d::Valid, [1, 3, 9, 11]);
        check(3, 4, [4, 2], PaddingConfig2d::Same, [1, 3, 8, 6]); // even kernel: uneven padding
        check(2, 3, [3, 3], PaddingConfig2d::Explicit(4, 1, 4, 1), [1, 2, 5, 4]); // padding > k/2
    }

    /// Where the kernel cannot run, `forward` is burn's conv, bit for bit.
    #[test]
    #[cfg_attr(
        any(host_avx512, host_avx2),
        ignore = "this CPU has AVX-512F or AVX2 + FMA: forward() runs the kernel"
    )]
    fn without_the_kernel_forward_is_burns_conv() {
        let dev = device();
        let conv = Conv2dConfig::new([3, 4], [3, 3])
            .with_padding(PaddingConfig2d::Same)
            .init(&dev);
        let input = rand_tensor([1, 3, 6, 5], 7, &dev);
        assert!(!available());
        assert_eq!(to_vec(forward(&conv, input.clone())), to_vec(conv.forward(input)));
    }

    #[test]
    fn autodiff_keeps_the_input_gradient() {
        let dev = device().autodiff();
        let conv = Conv2dConfig::new([2, 3], [3, 3])
            .with_padding(PaddingConfig2d::Same)
            .init(&dev);
        let x = rand_tensor([1, 2, 6, 5], 3, &dev).require_grad();
        let y = forward(&conv, x.clone()).sum();
        let grads = y.backward();
        assert!(x.grad(&grads).is_some(), "the input must keep its gradient");
    }
}
