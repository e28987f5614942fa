//! Training's channel LayerNorm (every ConvNeXt block's norm and the encoders' and decoders'
//! LayerNorm2d) on the flex autodiff device, as one node with its own backward.
//!
//! burn's `LayerNorm` on a permuted `[B, H, W, C]` view records a mean, a variance, a subtraction, a
//! division, a scale and a shift, each an image-sized pass forward and more backward, over the short
//! channel axis of a strided view. Measured at one thread (notes/model-perf.md, session 23): the
//! LayerNorm2d of 8 channels at 4 × 256 × 128 took 8.7 ms forward and 15.6 ms backward against
//! PyTorch's 8.3 and 8.0. Here each pass reads x once and writes once, on tiles of pixels with the
//! channels as rows (the image's own NCHW layout, so no permute is materialised before it).
//!
//! For one pixel with channels x_c (c < C), μ = Σ x_c / C, σ² = Σ (x_c − μ)² / C, r = 1 / √(σ² + ε),
//! x̂_c = (x_c − μ) r, y_c = γ_c x̂_c + β_c; with g the output gradient and h_c = γ_c g_c:
//!
//! - dL/dx_c = r (h_c − mean(h) − x̂_c · mean(h x̂)) (the means over the pixel's channels),
//! - dL/dγ_c = Σ_pixels g_c x̂_c, dL/dβ_c = Σ_pixels g_c.
//!
//! The output comes in the input's layout (`Layout::Nchw`, LayerNorm2d) or channels-last
//! (`Layout::Nhwc`, the block's norm, whose next layer is a Linear on channels-last rows): the
//! transpose is folded into the norm's own write. Sums over pixels are taken per tile and added in
//! tile order, so a step's gradients do not depend on how rayon schedules the tiles (resume equals an
//! uninterrupted run).

use burn::nn::LayerNorm;
use burn::prelude::*;
use burn_autodiff::Autodiff;
use burn_autodiff::checkpoint::base::Checkpointer;
use burn_autodiff::checkpoint::strategy::NoCheckpointing;
use burn_autodiff::grads::Gradients;
use burn_autodiff::ops::{Backward, Ops, OpsKind};
use burn_flex::Flex;
use rayon::prelude::*;

use super::conv_grad::to_flex;
use super::dense_conv::Out;
use super::fused_block::floats;
use crate::backend::KernelPath;

/// The flex autodiff backend as `Device::flex().autodiff()` makes it (no gradient checkpointing).
type FlexAd = Autodiff<Flex, NoCheckpointing>;

/// Pixels per tile: the tile's `[C][TILE]` rows of x, g and the scratch stay in L1 up to C = 16 and
/// in L2 beyond; a multiple of 16 lanes.
const TILE: usize = 64;
/// Tiles per rayon task (a task of 256 pixels amortises the scheduling).
const TILES_PER_TASK: usize = 4;

/// Where the output's (and so the output gradient's) channel axis lies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Layout {
    /// `[B, C, H, W]`, as the input.
    Nchw,
    /// `[B, H, W, C]`: the input permuted by `[0, 2, 3, 1]`.
    Nhwc,
}

/// The sizes and constants one call shares.
#[derive(Clone, Debug)]
struct Norm {
    batch: usize,
    c: usize,
    h: usize,
    w: usize,
    eps: f32,
    layout: Layout,
    /// `[C]`
    gamma: Vec<f32>,
    /// `[C]`
    beta: Vec<f32>,
    isa: Isa,
}

/// Which instruction set the loops are compiled for (the same Rust, vectorised by the compiler under
/// each target feature, so every path is the same arithmetic; tests run each the CPU has).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Isa {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Isa {
    fn selected() -> Self {
        match crate::backend::kernel_path() {
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx512 => Isa::Avx512,
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx2 => Isa::Avx2,
            _ => Isa::Portable,
        }
    }
}

impl Norm {
    /// Pixels per image, H·W.
    fn hw(&self) -> usize {
        self.h * self.w
    }
}

#[derive(Debug)]
struct ChannelNormBackward;

impl Backward<Flex, 3> for ChannelNormBackward {
    /// x `[B, C, H, W]` as host floats, and the call's sizes and constants.
    type State = (Vec<f32>, Norm);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_gamma, node_beta] = ops.parents;
        let grad = grads.consume::<Flex>(&ops.node); // in the output's layout
        let (x, n) = ops.state;
        let g = floats(Tensor::<4>::from_primitive::<Flex>(grad));
        let (dx, dgamma, dbeta) = backward(&n, &x, &g);
        if let Some(node) = node_x {
            grads.register::<Flex>(node.id, to_flex(dx, [n.batch, n.c, n.h, n.w]));
        }
        if let Some(node) = node_gamma {
            grads.register::<Flex>(node.id, to_flex(dgamma, [n.c]));
        }
        if let Some(node) = node_beta {
            grads.register::<Flex>(node.id, to_flex(dbeta, [n.c]));
        }
    }
}

/// `norm` (epsilon `eps`) over the channel axis of `x [B, C, H, W]` through the node above, the
/// output in `layout`, where it applies: x on the flex autodiff device in f32 with the model's
/// kernels on, and a norm with a shift (β). `None` elsewhere: the caller runs burn's ops.
pub(crate) fn channel_norm(norm: &LayerNorm, eps: f32, x: &Tensor<4>, layout: Layout) -> Option<Tensor<4>> {
    if !crate::backend::flex_training(x) {
        return None;
    }
    let beta = norm.beta.as_ref()?;
    let [batch, c, h, w] = x.dims();
    let xa = x.clone().try_into_primitive::<FlexAd>().ok()?;
    let ga = norm.gamma.val().try_into_primitive::<FlexAd>().ok()?;
    let ba = beta.val().try_into_primitive::<FlexAd>().ok()?;
    let n = Norm {
        batch,
        c,
        h,
        w,
        eps,
        layout,
        gamma: floats(norm.gamma.val()),
        beta: floats(beta.val()),
        isa: Isa::selected(),
    };
    let out_dims = match layout {
        Layout::Nchw => [batch, c, h, w],
        Layout::Nhwc => [batch, h, w, c],
    };
    let prepared = ChannelNormBackward
        .prepare::<NoCheckpointing>([xa.node(), ga.node(), ba.node()])
        .compute_bound()
        .stateful();
    let xs = floats(Tensor::<4>::from_primitive::<Flex>(xa.into_primitive()));
    let y = to_flex(forward(&n, &xs), out_dims);
    let out = match prepared {
        OpsKind::Tracked(prep) => prep.finish((xs, n), y),
        OpsKind::UnTracked(prep) => prep.finish(y),
    };
    Some(Tensor::from_primitive::<FlexAd>(out))
}

/// The tiles of the whole batch: (image, first pixel, pixels), in order.
fn tiles(n: &Norm) -> Vec<(usize, usize, usize)> {
    let per = n.hw().div_ceil(TILE);
    (0..n.batch * per)
        .map(|t| {
            let (b, j0) = (t / per, t % per * TILE);
            (b, j0, TILE.min(n.hw() - j0))
        })
        .collect()
}

/// y in `n.layout` from x `[B, C, H, W]`.
fn forward(n: &Norm, x: &[f32]) -> Vec<f32> {
    assert_eq!(x.len(), n.batch * n.c * n.hw(), "input size");
    let mut y = vec![0.0f32; x.len()];
    let out = Out(y.as_mut_ptr());
    tiles(n).par_chunks(TILES_PER_TASK).for_each_init(
        || vec![0.0f32; n.c * TILE],
        |scratch, tasks| {
            for &(b, j0, len) in tasks {
                // SAFETY: the tile's elements of y (its pixels of image b, every channel) are written
                // by this task alone; `isa` is one the CPU has (`Isa::selected`, or the tests' check).
                unsafe { dispatch_forward(n, x, out, b, j0, len, scratch) };
            }
        },
    );
    y
}

/// (dL/dx `[B, C, H, W]`, dL/dγ `[C]`, dL/dβ `[C]`) from x and g (in `n.layout`).
fn backward(n: &Norm, x: &[f32], g: &[f32]) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    assert_eq!(x.len(), n.batch * n.c * n.hw(), "input size");
    assert_eq!(g.len(), x.len(), "gradient size");
    let mut dx = vec![0.0f32; x.len()];
    let out = Out(dx.as_mut_ptr());
    let c = n.c;
    // Per task: Σ g x̂ and Σ g per channel, [2C]; added in task order below.
    let partial: Vec<Vec<f32>> = tiles(n)
        .par_chunks(TILES_PER_TASK)
        .map_init(
            || vec![0.0f32; 3 * c * TILE],
            |scratch, tasks| {
                let mut sums = vec![0.0f32; 2 * c];
                for &(b, j0, len) in tasks {
                    // SAFETY: as in `forward`, for dx.
                    unsafe { dispatch_backward(n, x, g, out, b, j0, len, scratch, &mut sums) };
                }
                sums
            },
        )
        .collect();
    let mut dgamma = vec![0.0f32; c];
    let mut dbeta = vec![0.0f32; c];
    for s in &partial {
        for ch in 0..c {
            dgamma[ch] += s[ch];
            dbeta[ch] += s[c + ch];
        }
    }
    (dx, dgamma, dbeta)
}

/// # Safety
/// `n.isa` must be one the CPU has; no other thread writes this tile's elements of `out`.
#[allow(clippy::too_many_arguments)]
unsafe fn dispatch_forward(n: &Norm, x: &[f32], out: Out, b: usize, j0: usize, len: usize, s: &mut [f32]) {
    unsafe {
        match n.isa {
            Isa::Portable => tile_forward(n, x, out, b, j0, len, s),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => tile_forward_avx2(n, x, out, b, j0, len, s),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => tile_forward_avx512(n, x, out, b, j0, len, s),
        }
    }
}

/// # Safety
/// As [`dispatch_forward`], for dx.
#[allow(clippy::too_many_arguments)]
unsafe fn dispatch_backward(
    n: &Norm,
    x: &[f32],
    g: &[f32],
    out: Out,
    b: usize,
    j0: usize,
    len: usize,
    s: &mut [f32],
    sums: &mut [f32],
) {
    unsafe {
        match n.isa {
            Isa::Portable => tile_backward(n, x, g, out, b, j0, len, s, sums),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => tile_backward_avx2(n, x, g, out, b, j0, len, s, sums),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => tile_backward_avx512(n, x, g, out, b, j0, len, s, sums),
        }
    }
}

/// `$name` = `$body` compiled with `$feature` on: the same loops, vectorised by the compiler for that
/// instruction set.
#[cfg(target_arch = "x86_64")]
macro_rules! with_feature {
    ($name:ident, $feature:literal, $body:ident($($arg:ident: $ty:ty),*)) => {
        #[target_feature(enable = $feature)]
        #[allow(clippy::too_many_arguments)]
        unsafe fn $name($($arg: $ty),*) {
            unsafe { $body($($arg),*) }
        }
    };
}

#[cfg(target_arch = "x86_64")]
with_feature!(tile_forward_avx2, "avx2,fma", tile_forward(n: &Norm, x: &[f32], out: Out, b: usize, j0: usize, len: usize, s: &mut [f32]));
#[cfg(target_arch = "x86_64")]
with_feature!(tile_forward_avx512, "avx512f", tile_forward(n: &Norm, x: &[f32], out: Out, b: usize, j0: usize, len: usize, s: &mut [f32]));
#[cfg(target_arch = "x86_64")]
with_feature!(tile_backward_avx2, "avx2,fma", tile_backward(n: &Norm, x: &[f32], g: &[f32], out: Out, b: usize, j0: usize, len: usize, s: &mut [f32], sums: &mut [f32]));
#[cfg(target_arch = "x86_64")]
with_feature!(tile_backward_avx512, "avx512f", tile_backward(n: &Norm, x: &[f32], g: &[f32], out: Out, b: usize, j0: usize, len: usize, s: &mut [f32], sums: &mut [f32]));

/// Per pixel of the tile: μ and r = 1 / √(σ² + ε) into `mean`, `rstd` (two passes over the channel
/// rows, as burn's and PyTorch's norms, rather than E[x²] − μ², which cancels).
#[inline(always)]
fn stats(n: &Norm, x: &[f32], base: usize, len: usize, mean: &mut [f32; TILE], rstd: &mut [f32; TILE]) {
    let (inv_c, hw) = (1.0 / n.c as f32, n.hw());
    *mean = [0.0; TILE];
    for ch in 0..n.c {
        let row = &x[base + ch * hw..][..len];
        for (m, &v) in mean.iter_mut().zip(row) {
            *m += v;
        }
    }
    mean.iter_mut().for_each(|m| *m *= inv_c);
    *rstd = [0.0; TILE];
    for ch in 0..n.c {
        let row = &x[base + ch * hw..][..len];
        for ((q, &m), &v) in rstd.iter_mut().zip(mean.iter()).zip(row) {
            let d = v - m;
            *q += d * d;
        }
    }
    rstd.iter_mut().for_each(|q| *q = 1.0 / (*q * inv_c + n.eps).sqrt());
}

/// One tile of the forward: pixels `j0..j0 + len` of image `b`. `s` holds `[C][TILE]` for the
/// channels-last transpose.
///
/// # Safety
/// No other thread writes this tile's elements of `out` (y, laid out as `n.layout`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn tile_forward(n: &Norm, x: &[f32], out: Out, b: usize, j0: usize, len: usize, s: &mut [f32]) {
    let (c, hw) = (n.c, n.hw());
    let base = b * c * hw + j0;
    let mut mean = [0.0f32; TILE];
    let mut rstd = [0.0f32; TILE];
    stats(n, x, base, len, &mut mean, &mut rstd);
    for ch in 0..c {
        let row = &x[base + ch * hw..][..len];
        let (gm, bt) = (n.gamma[ch], n.beta[ch]);
        // SAFETY: Nchw writes this tile's own row segment of y; Nhwc writes the scratch.
        let dst: &mut [f32] = match n.layout {
            Layout::Nchw => unsafe { std::slice::from_raw_parts_mut(out.at(base + ch * hw), len) },
            Layout::Nhwc => &mut s[ch * TILE..ch * TILE + len],
        };
        for (((d, &v), &m), &r) in dst.iter_mut().zip(row).zip(&mean).zip(&rstd) {
            *d = (v - m) * r * gm + bt;
        }
    }
    if n.layout == Layout::Nhwc {
        // y[b, j, c] for the tile's pixels j: one run of len·C floats.
        // SAFETY: the tile's pixels' channel rows of y, written by this task alone.
        let dst = unsafe { std::slice::from_raw_parts_mut(out.at((b * hw + j0) * c), len * c) };
        for (j, px) in dst.chunks_exact_mut(c).enumerate() {
            for (ch, d) in px.iter_mut().enumerate() {
                *d = s[ch * TILE + j];
            }
        }
    }
}

/// One tile of the backward: dx for pixels `j0..j0 + len` of image `b`, and the tile's Σ g x̂ and
/// Σ g per channel added to `sums [2C]`. `s` holds `[3][C][TILE]`: g's rows (transposed from
/// channels-last), x̂'s rows, γ g's rows.
///
/// # Safety
/// No other thread writes this tile's elements of `out` (dx, `[B, C, H, W]`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn tile_backward(
    n: &Norm,
    x: &[f32],
    g: &[f32],
    out: Out,
    b: usize,
    j0: usize,
    len: usize,
    s: &mut [f32],
    sums: &mut [f32],
) {
    let (c, hw) = (n.c, n.hw());
    let base = b * c * hw + j0;
    let inv_c = 1.0 / c as f32;
    let mut mean = [0.0f32; TILE];
    let mut rstd = [0.0f32; TILE];
    stats(n, x, base, len, &mut mean, &mut rstd);
    let (gs, rest) = s.split_at_mut(c * TILE);
    let (xh, hs) = rest.split_at_mut(c * TILE);
    match n.layout {
        Layout::Nchw => {
            for ch in 0..c {
                gs[ch * TILE..ch * TILE + len].copy_from_slice(&g[base + ch * hw..][..len]);
            }
        }
        Layout::Nhwc => {
            let src = &g[(b * hw + j0) * c..][..len * c];
            for (j, px) in src.chunks_exact(c).enumerate() {
                for (ch, &v) in px.iter().enumerate() {
                    gs[ch * TILE + j] = v;
                }
            }
        }
    }
    // mean(h) and mean(h x̂) per pixel, with h = γ g.
    let mut mh = [0.0f32; TILE];
    let mut mhx = [0.0f32; TILE];
    for ch in 0..c {
        let row = &x[base + ch * hw..][..len];
        let gr = &gs[ch * TILE..ch * TILE + len];
        let xr = &mut xh[ch * TILE..ch * TILE + len];
        let hr = &mut hs[ch * TILE..ch * TILE + len];
        let gm = n.gamma[ch];
        for j in 0..len {
            let xhat = (row[j] - mean[j]) * rstd[j];
            let h = gm * gr[j];
            xr[j] = xhat;
            hr[j] = h;
            mh[j] += h;
            mhx[j] += h * xhat;
        }
        sums[ch] += dot(gr, xr);
        sums[c + ch] += lane_sum(gr);
    }
    for j in 0..len {
        mh[j] *= inv_c;
        mhx[j] *= inv_c;
    }
    for ch in 0..c {
        // SAFETY: this tile's own row segment of dx.
        let dst = unsafe { std::slice::from_raw_parts_mut(out.at(base + ch * hw), len) };
        let xr = &xh[ch * TILE..ch * TILE + len];
        let hr = &hs[ch * TILE..ch * TILE + len];
        for j in 0..len {
            dst[j] = rstd[j] * (hr[j] - mh[j] - xr[j] * mhx[j]);
        }
    }
}

/// Σ a·b in 16 independent lanes (so it vectorises without reassociating one running sum).
#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let (ac, bc) = (a.chunks_exact(16), b.chunks_exact(16));
    let tail: f32 = ac.remainder().iter().zip(bc.remainder()).map(|(p, q)| p * q).sum();
    for (pa, pb) in ac.zip(bc) {
        for l in 0..16 {
            acc[l] += pa[l] * pb[l];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// Σ a in 16 independent lanes.
#[inline(always)]
fn lane_sum(a: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let ac = a.chunks_exact(16);
    let tail: f32 = ac.remainder().iter().sum();
    for pa in ac {
        for l in 0..16 {
            acc[l] += pa[l];
        }
    }
    acc.iter().sum::<f32>() + tail
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::LayerNormConfig;
    use burn::tensor::Distribution;

    fn max_abs<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> f32 {
        (a - b).abs().max().into_scalar::<f32>()
    }

    /// The instruction sets this CPU can run (each the same loops compiled for it).
    fn isas() -> Vec<Isa> {
        #[allow(unused_mut)]
        let mut v = vec![Isa::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                v.push(Isa::Avx2);
            }
            if std::is_x86_feature_detected!("avx512f") {
                v.push(Isa::Avx512);
            }
        }
        v
    }

    /// A norm with non-trivial γ and β, so both enter the value and the gradients.
    fn norm(c: usize, dev: &Device) -> LayerNorm {
        let mut ln = LayerNormConfig::new(c).with_epsilon(1e-6).init(dev);
        ln.gamma = burn::module::Param::from_tensor(
            Tensor::<1>::random([c], Distribution::Uniform(0.5, 1.5), dev).require_grad(),
        );
        ln.beta = Some(burn::module::Param::from_tensor(
            Tensor::<1>::random([c], Distribution::Uniform(-0.5, 0.5), dev).require_grad(),
        ));
        ln
    }

    /// Value and the three gradients against burn's LayerNorm on the permuted image (what the
    /// layers ran before), both layouts, on shapes with tiles cut short, one channel row per lane
    /// count and more, a single pixel.
    #[test]
    fn value_and_gradients_equal_burns_layer_norm() {
        let dev = Device::flex().autodiff();
        for [b, c, h, w] in [
            [2, 8, 9, 7],
            [1, 16, 16, 12],
            [3, 3, 5, 41],
            [1, 64, 1, 1],
            [2, 32, 8, 4],
        ] {
            let ln = norm(c, &dev);
            // Channels with an offset and unequal spread, so μ and σ matter.
            let x =
                (crate::test_util::rand_tensor([b, c, h, w], (b * c * h * w) as u64, &dev) * 2.0 + 0.3).require_grad();
            for layout in [Layout::Nchw, Layout::Nhwc] {
                let ours = channel_norm(&ln, 1e-6, &x, layout).expect("applies on flex autodiff");
                let theirs = ln.forward(x.clone().permute([0, 2, 3, 1])); // [B, H, W, C]
                let theirs = match layout {
                    Layout::Nchw => theirs.permute([0, 3, 1, 2]),
                    Layout::Nhwc => theirs,
                };
                let at = format!("{b}x{c}x{h}x{w} {layout:?}");
                assert_eq!(ours.dims(), theirs.dims(), "{at}");
                let d = max_abs(ours.clone(), theirs.clone());
                assert!(d < 1e-5, "forward differs by {d} at {at}");
                let r = Tensor::<4>::random(theirs.dims(), Distribution::Normal(0.0, 1.0), &dev);
                let g1 = (ours * r.clone()).sum().backward();
                let g2 = (theirs * r).sum().backward();
                // Relative to the gradient's scale: with few channels a pixel's σ can be small and
                // its gradient large (1 / σ).
                let want = x.grad(&g2).unwrap();
                let scale = want.clone().abs().max().into_scalar::<f32>().max(1.0);
                let gx = max_abs(x.grad(&g1).unwrap(), want) / scale;
                let gv = ln.gamma.val();
                let gg = max_abs(gv.grad(&g1).unwrap(), gv.grad(&g2).unwrap());
                let bv = ln.beta.as_ref().unwrap().val();
                let gb = max_abs(bv.grad(&g1).unwrap(), bv.grad(&g2).unwrap());
                assert!(gx < 1e-5, "x gradient differs by {gx} (relative) at {at}");
                assert!(gg < 1e-3, "gamma gradient differs by {gg} at {at}");
                assert!(gb < 1e-3, "beta gradient differs by {gb} at {at}");
            }
        }
    }

    /// Every instruction set the CPU has gives the portable loops' value and gradients (the
    /// test above runs only the one `DRAPE_KERNELS` selects).
    #[test]
    fn every_instruction_set_computes_the_same() {
        let [batch, c, h, w] = [2, 16, 13, 11];
        let mut rng = crate::noise::SplitMix64::new(5);
        let mut rand = |k: usize| -> Vec<f32> { (0..k).map(|_| (rng.next_unit() * 4.0 - 1.0) as f32).collect() };
        let x = rand(batch * c * h * w);
        let g = rand(batch * c * h * w);
        let (gamma, beta) = (rand(c), rand(c));
        for layout in [Layout::Nchw, Layout::Nhwc] {
            let n = |isa| Norm {
                batch,
                c,
                h,
                w,
                eps: 1e-6,
                layout,
                gamma: gamma.clone(),
                beta: beta.clone(),
                isa,
            };
            let y0 = forward(&n(Isa::Portable), &x);
            let (dx0, dg0, db0) = backward(&n(Isa::Portable), &x, &g);
            for isa in isas() {
                let y = forward(&n(isa), &x);
                let (dx, dg, db) = backward(&n(isa), &x, &g);
                let diff = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max);
                assert!(diff(&y, &y0) < 1e-5, "{isa:?} {layout:?} forward");
                assert!(diff(&dx, &dx0) < 1e-4, "{isa:?} {layout:?} dx");
                assert!(
                    diff(&dg, &dg0) < 1e-3 && diff(&db, &db0) < 1e-3,
                    "{isa:?} {layout:?} dγ, dβ"
                );
            }
        }
    }

    /// Off the autodiff device, or for a norm without β, the caller keeps burn's ops.
    #[test]
    fn declines_off_the_training_device() {
        let inf = Device::flex();
        let ln = LayerNormConfig::new(4).init(&inf);
        assert!(channel_norm(&ln, 1e-6, &Tensor::zeros([1, 4, 2, 2], &inf), Layout::Nchw).is_none());
        let ad = Device::flex().autodiff();
        let ln = LayerNormConfig::new(4).with_bias(false).init(&ad);
        assert!(channel_norm(&ln, 1e-6, &Tensor::zeros([1, 4, 2, 2], &ad), Layout::Nchw).is_none());
        let ln = LayerNormConfig::new(4).init(&ad);
        assert!(channel_norm(&ln, 1e-6, &Tensor::zeros([1, 4, 2, 2], &ad), Layout::Nchw).is_some());
    }
}
