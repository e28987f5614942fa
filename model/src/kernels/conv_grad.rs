//! Training's "same" convolutions on the flex autodiff device, with their own backward node.
//!
//! burn-autodiff asks the backend for a convolution's gradients (`conv2d_x_backward`,
//! `conv2d_weight_backward`), and burn-flex leaves both to burn's generic forms: the input gradient
//! as a transposed convolution, the weight gradient as a convolution whose "kernel" is the whole
//! output gradient (per group, for the depthwise ones). Measured at one thread (notes/model-perf.md,
//! session 22): the small config's level-1 upscaler (5×5, 3 → 32 → 16 → 16 → 8 → 3 channels at
//! 128×64, batch 4) took 101 ms forward and 797 ms backward, one 16 → 16 conv of it 20 ms forward and
//! 212 ms for its weight gradient alone; a ConvNeXt block's depthwise 7×7 at [4, 8, 256, 128] 6-10 ms
//! forward, 80-130 ms for its input gradient. Most of a training step's 1.1-1.5 s backward.
//!
//! For stride 1, dilation 1 and symmetric padding p = (k − 1) / 2 ("same", odd k), with g the
//! output gradient [B, Co, H, W] and ⋆ cross-correlation at padding p:
//!
//! - input gradient: dL/dx = g ⋆ w', w'[i, o, u, v] = w[o, i, k−1−u, k−1−v] (the kernel flipped, its
//!   channel axes swapped; per channel for a depthwise one): one forward convolution, on the
//!   direct kernel (dense) or burn-flex's fast depthwise path;
//! - weight gradient: dL/dw[o, i, u, v] = Σ_{b,q} g[b, o, q] · x[b, i, q + (u, v) − p] (x zero
//!   outside): for a dense convolution a matrix product of g [Co, HW] with the shifted copies of x
//!   [Ci·k·k, HW] per image (gemm); for a depthwise one k·k dot products of rows per channel;
//! - bias gradient: burn's (`conv2d_bias_backward`, a sum).

use burn::nn::conv::Conv2d;
use burn::prelude::*;
use burn_autodiff::checkpoint::base::Checkpointer;
use burn_autodiff::checkpoint::strategy::NoCheckpointing;
use burn_autodiff::grads::Gradients;
use burn_autodiff::ops::{Backward, Ops, OpsKind};
use burn_autodiff::{Autodiff, NodeId};
use burn_backend::TensorMetadata;
use burn_backend::ops::{ConvOptions, FloatTensorOps, ModuleOps};
use burn_flex::{Flex, FlexTensor};
use rayon::prelude::*;

use super::dense_conv::{self, ConvShape, padding};
use super::fused_block::floats;

/// The flex autodiff backend as `Device::flex().autodiff()` makes it (no gradient checkpointing).
type FlexAd = Autodiff<Flex, NoCheckpointing>;

/// Which convolution the node differentiates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    /// groups = 1, weight [Co, Ci, k, k].
    Dense,
    /// groups = C, weight [C, 1, k, k].
    Depthwise,
}

#[derive(Debug)]
struct SameConvBackward;

impl Backward<Flex, 3> for SameConvBackward {
    /// Checkpoints of x, the weight and the bias; the convolution's options and kind.
    type State = (NodeId, NodeId, NodeId, ConvOptions<2>, Kind);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, checkpointer: &mut Checkpointer) {
        let [node_x, node_w, node_b] = ops.parents;
        let grad = grads.consume::<Flex>(&ops.node); // [B, Co, H, W]
        let (xs, ws, bs, options, kind) = ops.state;
        let x = checkpointer.retrieve_node_output::<FlexTensor>(xs); // [B, Ci, H, W]
        let w = checkpointer.retrieve_node_output::<FlexTensor>(ws); // [Co, Ci/groups, k, k]
        let bias = checkpointer.retrieve_node_output::<FlexTensor>(bs); // [Co]
        if let Some(node) = node_x {
            let flipped = Flex::float_flip(w.clone(), &[2, 3]);
            let w_t = match kind {
                Kind::Dense => Flex::float_swap_dims(flipped, 0, 1), // [Ci, Co, k, k]
                Kind::Depthwise => flipped,                          // [C, 1, k, k]
            };
            grads.register::<Flex>(node.id, same_conv(kind, grad.clone(), w_t, None, options.clone()));
        }
        if let Some(node) = node_w {
            let [co, ci, k, _] = w.shape().dims();
            let gw = match kind {
                Kind::Dense => dense_weight_grad(x.clone(), grad.clone(), [co, ci, k]),
                Kind::Depthwise => depthwise_weight_grad(x.clone(), grad.clone(), k),
            };
            grads.register::<Flex>(node.id, gw);
        }
        if let Some(node) = node_b {
            grads.register::<Flex>(node.id, Flex::conv2d_bias_backward(x, bias, grad));
        }
    }
}

/// `conv` applied to `x [B, Ci, H, W]` through the node above, where it applies: x on the flex
/// autodiff device in f32 with the model's kernels on, stride and dilation 1, an odd square kernel
/// with "same" padding, a bias, groups 1 (dense) or one filter per channel (depthwise). `None`
/// elsewhere: the caller runs burn's convolution.
pub(crate) fn forward(conv: &Conv2d, x: &Tensor<4>) -> Option<Tensor<4>> {
    let [_, c, _, _] = x.dims();
    let [co, ci, kh, kw] = conv.weight.dims();
    let p = kh / 2;
    let same = kh == kw && !kh.is_multiple_of(2) && padding(&conv.padding, [kh, kw]) == [p; 4];
    let plain = conv.stride == [1, 1] && conv.dilation == [1, 1];
    let kind = match conv.groups {
        1 if ci == c => Kind::Dense,
        g if g == c && ci == 1 && co == c => Kind::Depthwise,
        _ => return None,
    };
    let bias = conv.bias.as_ref()?;
    if !crate::backend::flex_training(x) || !same || !plain {
        return None;
    }
    let xa = x.clone().try_into_primitive::<FlexAd>().ok()?;
    let wa = conv.weight.val().try_into_primitive::<FlexAd>().ok()?;
    let ba = bias.val().try_into_primitive::<FlexAd>().ok()?;
    let options = ConvOptions::new([1, 1], [p, p], [1, 1], conv.groups);
    let out = match SameConvBackward
        .prepare::<NoCheckpointing>([xa.node(), wa.node(), ba.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(mut prep) => {
            let state = (
                prep.checkpoint(&xa),
                prep.checkpoint(&wa),
                prep.checkpoint(&ba),
                options.clone(),
                kind,
            );
            let y = same_conv(
                kind,
                xa.into_primitive(),
                wa.into_primitive(),
                Some(ba.into_primitive()),
                options,
            );
            prep.finish(state, y)
        }
        OpsKind::UnTracked(prep) => prep.finish(same_conv(
            kind,
            xa.into_primitive(),
            wa.into_primitive(),
            Some(ba.into_primitive()),
            options,
        )),
    };
    Some(Tensor::from_primitive::<FlexAd>(out))
}

/// The "same" convolution `x [B, Ci, H, W]` ⋆ `w` (+ bias): a dense one on the crate's direct kernel
/// where the CPU has one (burn-flex's generic convolution took 5-7× its time on the upscalers'
/// shapes), else burn-flex's (its depthwise path is fast).
fn same_conv(
    kind: Kind,
    x: FlexTensor,
    w: FlexTensor,
    bias: Option<FlexTensor>,
    options: ConvOptions<2>,
) -> FlexTensor {
    same_conv_on(dense_conv::available(), kind, x, w, bias, options)
}

/// [`same_conv`] with the direct kernel's use given (tests run both ways on one CPU).
fn same_conv_on(
    direct: bool,
    kind: Kind,
    x: FlexTensor,
    w: FlexTensor,
    bias: Option<FlexTensor>,
    options: ConvOptions<2>,
) -> FlexTensor {
    if kind == Kind::Depthwise || !direct {
        return Flex::conv2d(x, w, bias, options);
    }
    let (xs, x_dims) = host(x);
    let (ws, w_dims) = host(w);
    let bs = bias.map(|b| floats(Tensor::<1>::from_primitive::<Flex>(b)));
    let s = ConvShape::of(x_dims, w_dims, [w_dims[2] / 2; 4]); // "same": p = k / 2 on every side
    to_flex(
        dense_conv::conv2d_f32(&xs, &ws, bs.as_deref(), &s),
        [s.batch, s.cout, s.h, s.w],
    )
}

/// A flex primitive as a plain `Vec` (row-major) and its shape.
fn host(t: FlexTensor) -> (Vec<f32>, [usize; 4]) {
    let dims = t.shape().dims();
    (floats(Tensor::<4>::from_primitive::<Flex>(t)), dims)
}

/// Host floats (row-major) as a flex primitive of `shape`.
pub(super) fn to_flex<const D: usize>(v: Vec<f32>, shape: [usize; D]) -> FlexTensor {
    let t = Tensor::<D>::from_data(TensorData::new(v, shape), &Device::flex());
    t.try_into_primitive::<Flex>().expect("a flex tensor")
}

/// dL/dw `[Co, Ci, k, k]` of a dense "same" convolution, one gemm per image and kernel tap (u, v)
/// with no shifted copies: x is zero-padded once to rows of width W + 2p and g laid out on the same
/// row width (zeros in its last 2p columns), so that tap (u, v)'s window of every padded input plane
/// is one contiguous run, offset u·(W + 2p) + v, of the length of g's rows, and
/// dL/dw[·, ·, u, v] `[Co, Ci]` = Σ_b g'_b `[Co, L]` · window_b(u, v)ᵀ `[L, Ci]`, L = H·(W + 2p).
/// The taps run in parallel. (The first version materialised the shifted copies, `[B, Ci·k·k, HW]`:
/// 105 MB for the level-1 upscaler's 32 → 16 convolution, and its weight gradient took 4.4 × the
/// convolution's forward time, memory-bound; notes/model-perf.md, session 23.)
fn dense_weight_grad(x: FlexTensor, g: FlexTensor, [co, ci, k]: [usize; 3]) -> FlexTensor {
    let (xs, [b, _, h, w]) = host(x);
    let (gs, _) = host(g);
    let p = k / 2;
    let wp = w + 2 * p; // the padded row width
    let plane = (h + 2 * p) * wp; // one padded input plane
    let len = h * wp; // one output plane on padded rows: every window's length
    // [B, Ci, H + 2p, W + 2p], and k spare zeros: the last window runs up to k − 2 elements past
    // its plane's end (over columns where g' is zero; within the buffer, the next plane or these).
    let mut xp = vec![0.0f32; b * ci * plane + k];
    xp[..b * ci * plane]
        .par_chunks_mut(plane)
        .zip(xs.par_chunks(h * w))
        .for_each(|(dst, src)| {
            for (r, row) in src.chunks_exact(w).enumerate() {
                dst[(r + p) * wp + p..(r + p) * wp + p + w].copy_from_slice(row);
            }
        });
    let mut gp = vec![0.0f32; b * co * len]; // [B, Co, H, W + 2p], zero in the last 2p columns
    gp.par_chunks_mut(wp)
        .zip(gs.par_chunks(w))
        .for_each(|(dst, src)| dst[..w].copy_from_slice(src));
    let taps: Vec<Vec<f32>> = (0..k * k)
        .into_par_iter()
        .map(|tap| {
            let off = (tap / k) * wp + tap % k;
            let mut dw = vec![0.0f32; co * ci]; // [Co, Ci] at tap (u, v)
            for bi in 0..b {
                let lhs = &gp[bi * co * len..(bi + 1) * co * len]; // [Co, L], rows contiguous
                let rhs = &xp[bi * ci * plane + off..]; // column i: plane i's window
                debug_assert!((ci - 1) * plane + len <= rhs.len());
                // SAFETY: every index the product reads lies inside `lhs` ([Co, L] at row stride L)
                // or `rhs` (Ci columns of L elements at stride `plane`, asserted above), and `dw`
                // holds the [Co, Ci] it writes; the three slices do not overlap.
                unsafe {
                    gemm::gemm(
                        co,
                        ci,
                        len,
                        dw.as_mut_ptr(),
                        1,
                        ci as isize,
                        bi > 0,
                        lhs.as_ptr(),
                        1,
                        len as isize,
                        rhs.as_ptr(),
                        plane as isize,
                        1,
                        1.0,
                        1.0,
                        false,
                        false,
                        false,
                        gemm::Parallelism::None,
                    );
                }
            }
            dw
        })
        .collect();
    let mut out = vec![0.0f32; co * ci * k * k]; // [Co, Ci, k, k]
    for (tap, dw) in taps.iter().enumerate() {
        for (oi, v) in dw.iter().enumerate() {
            out[oi * k * k + tap] = *v;
        }
    }
    to_flex(out, [co, ci, k, k])
}

/// dL/dw `[C, 1, k, k]` of a depthwise "same" convolution: per channel (in parallel) and image,
/// k·k dot products of the output gradient's rows with the input's shifted rows.
fn depthwise_weight_grad(x: FlexTensor, g: FlexTensor, k: usize) -> FlexTensor {
    let (xs, [b, c, h, w]) = host(x);
    let (gs, _) = host(g);
    let plane = h * w;
    let mut out = vec![0.0f32; c * k * k]; // [C, k, k]
    out.par_chunks_mut(k * k).enumerate().for_each(|(ch, dw)| {
        for bi in 0..b {
            let off = (bi * c + ch) * plane;
            plane_weight_grad(&xs[off..off + plane], &gs[off..off + plane], [h, w], k, dw);
        }
    });
    to_flex(out, [c, 1, k, k])
}

/// Adds one plane's Σ_q g[q] · x[q + (u − p, v − p)] to `dw [k, k]` (p = k / 2).
fn plane_weight_grad(x: &[f32], g: &[f32], [h, w]: [usize; 2], k: usize, dw: &mut [f32]) {
    let p = k / 2;
    for u in 0..k {
        // Output rows i whose input row i + u − p lies inside the plane.
        let (i0, i1) = (p.saturating_sub(u), (h + p).saturating_sub(u).min(h));
        for v in 0..k {
            let (j0, j1) = (p.saturating_sub(v), (w + p).saturating_sub(v).min(w));
            if j0 >= j1 {
                continue;
            }
            // 16 independent lanes, so the loop vectorises without reassociating a sum.
            let mut acc = [0.0f32; 16];
            let mut tail = 0.0f32;
            for i in i0..i1 {
                let gr = &g[i * w + j0..i * w + j1];
                let si = (i + u - p) * w;
                let xr = &x[si + j0 + v - p..si + j1 + v - p];
                let mut gc = gr.chunks_exact(16);
                let mut xc = xr.chunks_exact(16);
                for (a, b) in (&mut gc).zip(&mut xc) {
                    for l in 0..16 {
                        acc[l] += a[l] * b[l];
                    }
                }
                tail += gc
                    .remainder()
                    .iter()
                    .zip(xc.remainder())
                    .map(|(a, b)| a * b)
                    .sum::<f32>();
            }
            dw[u * k + v] += acc.iter().sum::<f32>() + tail;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::PaddingConfig2d;
    use burn::nn::conv::Conv2dConfig;
    use burn::tensor::Distribution;

    fn max_abs<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> f32 {
        (a - b).abs().max().into_scalar::<f32>()
    }

    /// Value and the three gradients against burn's own convolution and backward (the generic
    /// paths this node replaces), dense and depthwise, on shapes with odd sizes, rows longer and
    /// shorter than the 16 lanes, and every kernel the model uses.
    #[test]
    fn value_and_gradients_equal_burns_convolution() {
        let dev = Device::flex().autodiff();
        // (batch, in, out, h, w, k, depthwise)
        let cases = [
            (2, 3, 3, 9, 7, 3, true),
            (1, 8, 8, 16, 12, 7, true),
            (2, 4, 4, 6, 41, 7, true),
            (2, 3, 5, 9, 7, 3, false),
            (1, 6, 4, 12, 21, 5, false),
            (3, 2, 3, 5, 5, 5, false),
        ];
        for (b, ci, co, h, w, k, dw) in cases {
            let cfg = Conv2dConfig::new([ci, co], [k, k]).with_padding(PaddingConfig2d::Same);
            let conv = if dw { cfg.with_groups(ci) } else { cfg }.init(&dev);
            let x = Tensor::<4>::random([b, ci, h, w], Distribution::Normal(0.0, 1.0), &dev).require_grad();
            // A fixed random output weighting, so that every output pixel's gradient differs.
            let r = Tensor::<4>::random([b, co, h, w], Distribution::Normal(0.0, 1.0), &dev);
            let ours = forward(&conv, &x).expect("applies on flex autodiff");
            let theirs = conv.forward(x.clone());
            let at = format!("{b}x{ci}->{co}x{h}x{w} k{k} depthwise {dw}");
            assert!(max_abs(ours.clone(), theirs.clone()) < 1e-5, "forward differs at {at}");
            let g1 = (ours * r.clone()).sum().backward();
            let g2 = (theirs * r).sum().backward();
            let gx = max_abs(x.grad(&g1).unwrap(), x.grad(&g2).unwrap());
            let wv = conv.weight.val();
            let gw = max_abs(wv.grad(&g1).unwrap(), wv.grad(&g2).unwrap());
            let bv = conv.bias.as_ref().unwrap().val();
            let gb = max_abs(bv.grad(&g1).unwrap(), bv.grad(&g2).unwrap());
            assert!(gx < 1e-4, "x gradient differs by {gx} at {at}");
            assert!(gw < 1e-3, "weight gradient differs by {gw} at {at}");
            assert!(gb < 1e-3, "bias gradient differs by {gb} at {at}");
        }
    }

    /// The dense convolution on the direct kernel equals burn-flex's, which runs where the CPU has
    /// no kernel (`DRAPE_KERNELS=portable`, other architectures): both branches run here.
    #[test]
    #[cfg_attr(
        not(any(host_avx512, host_avx2)),
        ignore = "needs AVX-512F or AVX2 + FMA, the direct kernel's paths"
    )]
    fn the_dense_forward_is_the_same_on_either_branch() {
        assert!(
            dense_conv::available(),
            "the direct kernel cannot run (DRAPE_KERNELS forces another path)"
        );
        let inf = Device::flex();
        let prim = |t: Tensor<4>| t.try_into_primitive::<Flex>().unwrap();
        for (ci, co, k) in [(3, 32, 5), (16, 8, 3)] {
            let x = Tensor::<4>::random([2, ci, 9, 21], Distribution::Normal(0.0, 1.0), &inf);
            let w = Tensor::<4>::random([co, ci, k, k], Distribution::Normal(0.0, 0.2), &inf);
            let b = Tensor::<1>::random([co], Distribution::Normal(0.0, 1.0), &inf);
            let options = ConvOptions::new([1, 1], [k / 2, k / 2], [1, 1], 1);
            let run = |direct| {
                let bp = b.clone().try_into_primitive::<Flex>().unwrap();
                let y = same_conv_on(
                    direct,
                    Kind::Dense,
                    prim(x.clone()),
                    prim(w.clone()),
                    Some(bp),
                    options.clone(),
                );
                Tensor::<4>::from_primitive::<Flex>(y)
            };
            let d = max_abs(run(true), run(false));
            assert!(d < 1e-4, "{ci}->{co} k{k}: the branches differ by {d}");
        }
    }

    /// Off the autodiff device, or for a convolution the identities do not cover, the caller keeps
    /// burn's op.
    #[test]
    fn declines_where_the_identities_do_not_hold() {
        let ad = Device::flex().autodiff();
        let x = Tensor::<4>::zeros([1, 4, 8, 8], &ad);
        let same = |k| Conv2dConfig::new([4, 4], [k, k]).with_padding(PaddingConfig2d::Same);
        assert!(forward(&same(3).init(&ad), &x).is_some());
        assert!(forward(&same(3).with_groups(4).init(&ad), &x).is_some());
        assert!(forward(&same(3).with_groups(2).init(&ad), &x).is_none(), "grouped");
        assert!(
            forward(&Conv2dConfig::new([4, 4], [3, 3]).init(&ad), &x).is_none(),
            "valid padding"
        );
        assert!(
            forward(&same(3).with_stride([2, 2]).init(&ad), &x).is_none(),
            "stride 2"
        );
        assert!(forward(&same(3).with_bias(false).init(&ad), &x).is_none(), "no bias");
        let inf = Device::flex();
        assert!(
            forward(&same(3).init(&inf), &Tensor::zeros([1, 4, 8, 8], &inf)).is_none(),
            "inference"
        );
    }
}
