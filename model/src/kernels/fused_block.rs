//! The ConvNeXt block in one pass over the image, for inference on the CPU backend.
//!
//! Why (notes/model-perf.md, the ConvNeXt block sections): op by op, a block at 512×256 makes seven
//! passes over image-sized buffers (depthwise conv, permute, LayerNorm, Linear to 4C, GELU, Linear
//! back, permute + scale + residual), the 4C ones 67 MiB each at 32 channels; on these machines that
//! memory traffic, not the arithmetic, is the block's time. Here each thread takes a run of `P`
//! pixels of one image and does the whole block on it in cache: the depthwise conv into a
//! `[C][P]` buffer, the LayerNorm over its columns, the first pointwise layer into `[4C][P]` with the
//! GELU in place, and the second straight onto the output, which starts as `input + scale·bias`. The
//! image is read once (plus the conv's halo) and the output written once; no permutes at all, since a
//! 1×1 conv on `[C][P]` columns is the same GEMM as a Linear on channels-last rows.
//!
//! One driver ([`driver`]) for every instruction set; what differs per set is an [`Isa`]: the direct
//! convolution's microkernel for the pointwise layers (an `MR × NR` output block over K taps at given
//! offsets: here the rows of the `[C][P]` buffer, [`dense_conv::avx512`] 8 × 32 or
//! [`dense_conv::avx2`] 6 × 16), the depthwise taps in vector registers, and the column LayerNorm
//! compiled for that set. Only the flex device without autodiff, f32, a CPU with AVX-512 or AVX2 + FMA
//! (as `backend::kernel_path` chose), a depthwise conv with stride and dilation 1 that keeps the image
//! size takes this path; everything else (training, ndarray, wgpu, other CPUs) keeps burn's ops, so
//! gradients and the GPU path are burn's own.

use burn::prelude::*;

use crate::backend::flex_inference;
use crate::kernels::dense_conv;

/// The block's weights as plain slices, packed for one instruction set's microkernel.
pub(crate) struct BlockWeights {
    /// Channels `C`.
    pub(crate) c: usize,
    /// Depthwise kernel size `k` (square).
    pub(crate) k: usize,
    /// Depthwise padding: top, left (the output keeps the input's size).
    pub(crate) pad: [usize; 2],
    /// Depthwise weights `[C][k·k]` and bias `[C]`.
    pub(crate) dw: Vec<f32>,
    pub(crate) dw_bias: Vec<f32>,
    /// LayerNorm scale and shift `[C]`, epsilon.
    pub(crate) gamma: Vec<f32>,
    pub(crate) beta: Vec<f32>,
    pub(crate) eps: f32,
    /// The microkernel's output rows the pointwise weights are packed for.
    pub(crate) mr: usize,
    /// First pointwise layer C → 4C: weights packed `[panel][C][MR]`, bias `[4C]`.
    pub(crate) w1: Vec<f32>,
    pub(crate) b1: Vec<f32>,
    /// Second pointwise layer 4C → C with the layer scale folded in: packed `[panel][4C][MR]`, and
    /// `scale · bias` `[C]`.
    pub(crate) w2: Vec<f32>,
    pub(crate) b2: Vec<f32>,
}

/// A block's weights as the layer holds them (row-major, unpacked), for [`BlockWeights::pack`].
pub(crate) struct BlockParams {
    pub(crate) c: usize,
    pub(crate) k: usize,
    /// Depthwise padding: top, left.
    pub(crate) pad: [usize; 2],
    /// Depthwise `[C, 1, k, k]` and its bias `[C]`.
    pub(crate) dw: Vec<f32>,
    pub(crate) dw_bias: Vec<f32>,
    /// LayerNorm `[C]` and epsilon.
    pub(crate) gamma: Vec<f32>,
    pub(crate) beta: Vec<f32>,
    pub(crate) eps: f32,
    /// Pointwise C → 4C `[C, 4C]` (burn's Linear: `[d_in, d_out]`) and bias `[4C]`.
    pub(crate) w1: Vec<f32>,
    pub(crate) b1: Vec<f32>,
    /// Pointwise 4C → C `[4C, C]` and bias `[C]`.
    pub(crate) w2: Vec<f32>,
    pub(crate) b2: Vec<f32>,
    /// Layer scale `[C]`.
    pub(crate) scale: Vec<f32>,
}

/// Depthwise taps for at most [`TAPS_RUN`] output pixels: `out[i] = bias + Σ_{ky,kx} kern[ky·k + kx] ·
/// taps[ky·pw + kx + i]`; `taps` must hold `(k − 1)·pw + k − 1 + TAPS_RUN` floats.
type TapsFn = unsafe fn(kern: &[f32], k: usize, taps: &[f32], pw: usize, bias: f32, out: &mut [f32]);

/// LayerNorm over the rows of a column block, as [`ColumnNorm::apply`] documents.
type NormFn = unsafe fn(&ColumnNorm, *mut f32, usize, usize, &mut [f32], &mut [f32]);

/// Output pixels one call of a [`TapsFn`] covers (64: four zmm or eight ymm accumulators).
const TAPS_RUN: usize = 64;

/// One instruction set's parts of the fused block. Made only by [`Isa::avx512`] and [`Isa::avx2`],
/// which check the CPU: holding one is the promise its unsafe functions may run.
#[derive(Clone, Copy)]
pub(crate) struct Isa {
    /// Output rows × columns of the pointwise microkernel.
    mr: usize,
    nr: usize,
    kernel: dense_conv::Kernel,
    taps: TapsFn,
    norm: NormFn,
}

impl Isa {
    /// AVX-512F, where the CPU has it.
    #[cfg(target_arch = "x86_64")]
    pub(crate) fn avx512() -> Option<Self> {
        use dense_conv::avx512 as conv;
        std::is_x86_feature_detected!("avx512f").then_some(Self {
            mr: conv::MR,
            nr: conv::NR,
            kernel: conv::kernel,
            taps: avx512::taps,
            norm: avx512::norm,
        })
    }

    /// AVX2 + FMA, where the CPU has both.
    #[cfg(target_arch = "x86_64")]
    pub(crate) fn avx2() -> Option<Self> {
        use dense_conv::avx2 as conv;
        (std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")).then_some(Self {
            mr: conv::MR,
            nr: conv::NR,
            kernel: conv::kernel,
            taps: avx2::taps,
            norm: avx2::norm,
        })
    }

    /// The set `backend::kernel_path` chose, if the block has a kernel for it.
    pub(crate) fn selected() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        {
            if crate::backend::avx512_allowed() {
                return Self::avx512();
            }
            if crate::backend::avx2_allowed() {
                return Self::avx2();
            }
        }
        None
    }

    /// The microkernel's output rows (what [`BlockWeights::pack`] packs for).
    pub(crate) fn mr(&self) -> usize {
        self.mr
    }
}

/// Whether a block with depthwise conv `dwconv` takes the fused path on `x`.
pub(crate) fn applies(dwconv: &burn::nn::conv::Conv2d, x: &Tensor<4>) -> bool {
    let [c, _, kh, kw] = dwconv.weight.dims();
    let [_, _, h, w] = x.dims();
    let [t, b, l, r] = dense_conv::padding(&dwconv.padding, [kh, kw]);
    Isa::selected().is_some()
        && flex_inference(x)
        && dwconv.groups == c
        && dwconv.stride == [1, 1]
        && dwconv.dilation == [1, 1]
        && kh == kw
        && t + b + 1 == kh
        && l + r + 1 == kw
        && h > 0
        && w > 0
}

/// The block on the fused kernel of `isa`, with weights packed for it. Call only where [`applies`].
pub(crate) fn forward(isa: Isa, weights: &BlockWeights, x: Tensor<4>) -> Tensor<4> {
    let device = x.device();
    let dims = x.dims();
    let x = floats(x); // [B, C, H, W]
    let y = driver::forward(isa, weights, &x, dims, tile_pixels(weights.c));
    Tensor::from_data(TensorData::new(y, dims), &device)
}

/// Whether [`channel_norm`] runs for `x` (the CPU inference path with AVX-512 or AVX2).
pub(crate) fn channel_norm_applies(x: &Tensor<4>) -> bool {
    Isa::selected().is_some() && flex_inference(x)
}

/// `LayerNorm` (epsilon `eps`) over the channels of a `[B, C, H, W]` image (LayerNorm2d) without
/// permutes. Call only where [`channel_norm_applies`].
pub(crate) fn channel_norm(norm: &burn::nn::LayerNorm, eps: f32, x: Tensor<4>) -> Tensor<4> {
    let isa = Isa::selected().expect("channel_norm where channel_norm_applies");
    let device = x.device();
    let dims @ [batch, c, h, w] = x.dims();
    let gamma = floats(norm.gamma.val());
    let beta = floats_or_zeros(norm.beta.as_ref(), c);
    let mut v = floats(x);
    let cn = ColumnNorm {
        gamma: &gamma,
        beta: &beta,
        eps,
    };
    driver::channel_norm(isa, &cn, &mut v, batch, h * w);
    Tensor::from_data(TensorData::new(v, dims), &device)
}

/// A tensor's values (f32: the kernels' only type).
pub(crate) fn floats<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec::<f32>()
        .expect("the fused block runs on f32")
}

/// An optional bias or shift `[n]`, zeros where the layer has none.
pub(crate) fn floats_or_zeros(p: Option<&burn::module::Param<Tensor<1>>>, n: usize) -> Vec<f32> {
    p.map_or(vec![0.0; n], |b| floats(b.val()))
}

impl BlockWeights {
    /// Packs `p` for a microkernel of `mr` output rows ([`Isa::mr`]), the layer scale folded into
    /// the second layer.
    pub(crate) fn pack(p: BlockParams, mr: usize) -> Self {
        let c = p.c;
        let scale = p.scale;
        Self {
            c,
            k: p.k,
            pad: p.pad,
            dw: p.dw,
            dw_bias: p.dw_bias,
            gamma: p.gamma,
            beta: p.beta,
            eps: p.eps,
            mr,
            w1: pack(&p.w1, c, 4 * c, mr, |_| 1.0),
            b1: p.b1,
            w2: pack(&p.w2, 4 * c, c, mr, |co| scale[co]),
            b2: p.b2.iter().zip(&scale).map(|(b, s)| b * s).collect(),
        }
    }
}

/// `[d_in, d_out]` row-major weights into panels of `mr` outputs, `[panel][d_in][mr]`, each output's
/// column times `scale(output)`; lanes past `d_out` zero.
fn pack(w: &[f32], d_in: usize, d_out: usize, mr: usize, scale: impl Fn(usize) -> f32) -> Vec<f32> {
    assert_eq!(w.len(), d_in * d_out);
    let panels = d_out.div_ceil(mr);
    let mut packed = vec![0.0f32; panels * d_in * mr];
    for co in 0..d_out {
        let (panel, lane) = (co / mr, co % mr);
        let s = scale(co);
        for r in 0..d_in {
            packed[(panel * d_in + r) * mr + lane] = w[r * d_out + co] * s;
        }
    }
    packed
}

/// Pixels per task for `c` channels: the `[4C][P]` buffer at about 256 KiB (in L2 with the rest),
/// a multiple of 32 (every microkernel's column count divides it).
pub(crate) fn tile_pixels(c: usize) -> usize {
    ((65_536 / (4 * c)) / 32).max(1) * 32
}

/// LayerNorm over the channels (rows) of a `[C][stride]` buffer, column by column.
pub(crate) struct ColumnNorm<'a> {
    pub(crate) gamma: &'a [f32],
    pub(crate) beta: &'a [f32],
    pub(crate) eps: f32,
}

impl ColumnNorm<'_> {
    /// Normalises columns `0..n` of the C = `gamma.len()` rows at `base`, `stride` floats apart;
    /// `mean` and `m2` are scratch of at least `n` floats. Two-pass variance (the columns are in
    /// cache): no cancellation for large means. Plain loops, inlined into each instruction set's
    /// [`NormFn`], which the compiler vectorises for that set.
    ///
    /// # Safety
    /// `base` must be valid for reads and writes of C rows of `n` floats at that stride, which no
    /// one else touches meanwhile.
    #[inline(always)]
    unsafe fn apply(&self, base: *mut f32, stride: usize, n: usize, mean: &mut [f32], m2: &mut [f32]) {
        let c = self.gamma.len();
        // SAFETY: as the caller promised.
        let row = |ch: usize| unsafe { std::slice::from_raw_parts_mut(base.add(ch * stride), n) };
        let (mean, m2) = (&mut mean[..n], &mut m2[..n]);
        mean.fill(0.0);
        for ch in 0..c {
            mean.iter_mut().zip(&*row(ch)).for_each(|(m, v)| *m += v);
        }
        let inv_c = 1.0 / c as f32;
        mean.iter_mut().for_each(|m| *m *= inv_c);
        m2.fill(0.0);
        for ch in 0..c {
            m2.iter_mut()
                .zip(&*row(ch))
                .zip(&*mean)
                .for_each(|((q, v), m)| *q += (v - m) * (v - m));
        }
        m2.iter_mut().for_each(|q| *q = 1.0 / (*q * inv_c + self.eps).sqrt());
        for ch in 0..c {
            let (g, bt) = (self.gamma[ch], self.beta[ch]);
            row(ch)
                .iter_mut()
                .zip(&*mean)
                .zip(&*m2)
                .for_each(|((v, m), r)| *v = (*v - m) * r * g + bt);
        }
    }
}

/// The block and the channel norm on any [`Isa`]: tiles, scratch buffers, the depthwise padding
/// and the pointwise loops; the arithmetic is the set's.
pub(crate) mod driver {
    use rayon::prelude::*;

    use super::{BlockWeights, ColumnNorm, Isa, TAPS_RUN};
    use crate::activation::gelu_slice;
    use crate::kernels::dense_conv::Out;

    /// The fused block on `isa` with tasks of `p` pixels (a multiple of the microkernel's columns);
    /// `wt` packed for `isa` ([`BlockWeights::pack`] with [`Isa::mr`]).
    pub(crate) fn forward(isa: Isa, wt: &BlockWeights, x: &[f32], [batch, c, h, w]: [usize; 4], p: usize) -> Vec<f32> {
        assert_eq!(wt.mr, isa.mr, "weights packed for another microkernel");
        assert!(p > 0 && p.is_multiple_of(isa.nr), "tile of {p} pixels");
        assert_eq!(c, wt.c, "channels");
        assert_eq!(x.len(), batch * c * h * w, "input size");
        assert!(4 * c * p + isa.nr < u32::MAX as usize, "tile too large for u32 offsets");
        let hw = h * w;
        let mut out = vec![0.0f32; x.len()];
        if out.is_empty() {
            return out;
        }
        let tiles = hw.div_ceil(p);
        // Row r of a `[K][P]` scratch buffer starts r·P floats in.
        let offsets: Vec<u32> = (0..4 * c).map(|r| (r * p) as u32).collect();
        let base = Out(out.as_mut_ptr());
        (0..batch * tiles).into_par_iter().for_each_init(
            || Scratch::new(c, p),
            |s, task| {
                let (b, tile) = (task / tiles, task % tiles);
                let p0 = tile * p;
                let n = p.min(hw - p0);
                let image = &x[b * c * hw..][..c * hw];
                let run = Run {
                    x: image,
                    h,
                    w,
                    p0,
                    n,
                    p,
                };
                // SAFETY: the task writes only pixels p0..p0+n of image b in every channel of `out`,
                // which no other task writes.
                unsafe { tile_forward(isa, wt, &run, &offsets, s, Out(base.at(b * c * hw))) };
            },
        );
        out
    }

    /// Per-thread buffers: the normalised conv output `[C][P]`, the hidden layer `[4C][P]`, column
    /// statistics `[P]`. (The microkernel loads whole column tiles; P is a multiple of its columns,
    /// so a tile never passes the end of its row.)
    struct Scratch {
        d: Vec<f32>,
        hid: Vec<f32>,
        mean: Vec<f32>,
        m2: Vec<f32>,
        /// Zero-padded input rows of one channel for the depthwise conv.
        pad: Vec<f32>,
    }

    impl Scratch {
        fn new(c: usize, p: usize) -> Self {
            Self {
                d: vec![0.0; c * p],
                hid: vec![0.0; 4 * c * p],
                mean: vec![0.0; p],
                m2: vec![0.0; p],
                pad: Vec::new(),
            }
        }
    }

    /// One task's pixels: `p0..p0+n` of one image `x` `[C][H·W]`, in scratch buffers of `p` columns.
    struct Run<'a> {
        x: &'a [f32],
        h: usize,
        w: usize,
        p0: usize,
        n: usize,
        p: usize,
    }

    /// One task: the block at `run`'s pixels, written into `out` (that image's `[C][H·W]` output).
    ///
    /// # Safety
    /// `out` must be writable at pixels `p0..p0+n` of every channel by this caller alone.
    unsafe fn tile_forward(isa: Isa, wt: &BlockWeights, run: &Run, offsets: &[u32], s: &mut Scratch, out: Out) {
        let &Run { x, h, w, p0, n, p } = run;
        let c = wt.c;
        let hw = h * w;
        depthwise(isa, wt, run, &mut s.d, &mut s.pad);
        let norm = ColumnNorm {
            gamma: &wt.gamma,
            beta: &wt.beta,
            eps: wt.eps,
        };
        // SAFETY: `s.d` holds C rows of `p ≥ n` floats; `isa` exists only where its CPU does.
        unsafe { (isa.norm)(&norm, s.d.as_mut_ptr(), p, n, &mut s.mean, &mut s.m2) };
        // Hidden layer: hid[4C][P] = W1 · d + b1, then GELU.
        let b1 = Some(&wt.b1[..]);
        // SAFETY: `d` is C rows and `hid` 4C rows of `p` floats.
        unsafe {
            pointwise(
                isa,
                &wt.w1,
                &offsets[..c],
                s.d.as_ptr(),
                s.hid.as_mut_ptr(),
                p,
                4 * c,
                n,
                b1,
            )
        };
        for row in s.hid[..4 * c * p].chunks_exact_mut(p) {
            gelu_slice(&mut row[..n]);
        }
        // Output: x + scale·b2, then += (scale·W2) · hid.
        for ch in 0..c {
            let src = &x[ch * hw + p0..][..n];
            let b2 = wt.b2[ch];
            // SAFETY: pixels p0..p0+n of channel ch belong to this task.
            let dst = unsafe { std::slice::from_raw_parts_mut(out.at(ch * hw + p0), n) };
            dst.iter_mut().zip(src).for_each(|(d, v)| *d = v + b2);
        }
        // SAFETY: `hid` is 4C rows of `p` floats; this task owns pixels p0..p0+n of every channel.
        unsafe { pointwise(isa, &wt.w2, offsets, s.hid.as_ptr(), out.at(p0), hw, c, n, None) };
    }

    /// `dst[co][j] (+)= Σ_r a[co][r] · src[offsets[r] + j]` for `co < m`, `j < n`, on `isa`'s
    /// microkernel: `a` packed in panels of MR outputs (`[panel][K][MR]`, K = `offsets.len()`),
    /// `dst` rows `dst_rs` floats apart. Starts from `bias` where given, else accumulates onto `dst`.
    ///
    /// # Safety
    /// `src` must be readable at every `offsets[r] + j` for `j < n` rounded up to NR, and `dst`
    /// writable at `co·dst_rs + j` for `co < m`, `j < n`, by this caller alone.
    #[allow(clippy::too_many_arguments)]
    unsafe fn pointwise(
        isa: Isa,
        a: &[f32],
        offsets: &[u32],
        src: *const f32,
        dst: *mut f32,
        dst_rs: usize,
        m: usize,
        n: usize,
        bias: Option<&[f32]>,
    ) {
        let (mr, nr) = (isa.mr, isa.nr);
        let k = offsets.len();
        for panel in 0..m.div_ceil(mr) {
            let a = &a[panel * k * mr..][..k * mr];
            let lanes = mr.min(m - panel * mr);
            let bias = bias.map(|b| &b[panel * mr..panel * mr + lanes]);
            for x0 in (0..n).step_by(nr) {
                // SAFETY: as the caller promised, for this panel's rows and this tile's columns;
                // `isa` exists only where its CPU does.
                unsafe {
                    (isa.kernel)(
                        a,
                        offsets,
                        src.add(x0),
                        dst.add(panel * mr * dst_rs + x0),
                        dst_rs,
                        lanes,
                        nr.min(n - x0),
                        bias,
                    )
                };
            }
        }
    }

    /// The depthwise conv (zero padding, output the input's size) at pixels `p0..p0+n` of the
    /// flattened image, into `d[ch][j]` for pixel `p0 + j`. Per channel, the rows the run needs are
    /// copied into a zero-padded buffer `pad` (`[rows][W + k − 1 + 64]`), so that every tap is a plain
    /// unaligned load; [`TAPS_RUN`] output pixels at a time stay in registers over the k² taps.
    fn depthwise(isa: Isa, wt: &BlockWeights, run: &Run, d: &mut [f32], pad: &mut Vec<f32>) {
        let &Run { x, h, w, p0, n, p } = run;
        let (k, [pt, pl]) = (wt.k, wt.pad);
        let (y_first, y_last) = (p0 / w, (p0 + n - 1) / w);
        let rows = y_last - y_first + k;
        let pw = w + k - 1 + TAPS_RUN; // the last run of a row may read past the row
        pad.clear();
        pad.resize(rows * pw, 0.0); // margins and rows outside the image stay zero for every channel
        for ch in 0..wt.c {
            let plane = &x[ch * h * w..][..h * w];
            for r in 0..rows {
                if let Some(iy) = (y_first + r).checked_sub(pt).filter(|&iy| iy < h) {
                    pad[r * pw + pl..][..w].copy_from_slice(&plane[iy * w..][..w]);
                }
            }
            let kern = &wt.dw[ch * k * k..][..k * k];
            let bias = wt.dw_bias[ch];
            // The run of pixels split into row segments.
            let mut j = 0;
            while j < n {
                let (y, x0) = ((p0 + j) / w, (p0 + j) % w);
                let len = (w - x0).min(n - j);
                let taps = &pad[(y - y_first) * pw + x0..];
                let out = &mut d[ch * p + j..][..len];
                for xo in (0..len).step_by(TAPS_RUN) {
                    let count = (len - xo).min(TAPS_RUN);
                    // SAFETY: `taps` from xo on holds (k − 1)·pw + k − 1 + TAPS_RUN floats (the pad's
                    // rows are pw wide with TAPS_RUN of slack); `isa` exists only where its CPU does.
                    unsafe { (isa.taps)(kern, k, &taps[xo..], pw, bias, &mut out[xo..xo + count]) };
                }
                j += len;
            }
        }
    }

    /// LayerNorm over the channels of `[B, C, H·W]` images in place, columns in chunks of 256 pixels
    /// on rayon's threads.
    pub(crate) fn channel_norm(isa: Isa, norm: &ColumnNorm, x: &mut [f32], batch: usize, hw: usize) {
        let c = norm.gamma.len();
        assert_eq!(x.len(), batch * c * hw, "image size");
        const CHUNK: usize = 256;
        let chunks = hw.div_ceil(CHUNK);
        let base = Out(x.as_mut_ptr());
        (0..batch * chunks).into_par_iter().for_each_init(
            || (vec![0.0f32; CHUNK], vec![0.0f32; CHUNK]),
            |(mean, m2), task| {
                let (b, j0) = (task / chunks, task % chunks * CHUNK);
                // SAFETY: this task alone touches columns j0..j0+n of image b; `isa` exists only
                // where its CPU does.
                unsafe { (isa.norm)(norm, base.at(b * c * hw + j0), hw, CHUNK.min(hw - j0), mean, m2) };
            },
        );
    }
}

/// Depthwise taps `V` vectors of `L` lanes at a time, written once per instruction set by a macro:
/// the sets differ only in their vector type and intrinsics, and a generic over those would need a
/// SIMD abstraction this crate does not otherwise carry.
#[cfg(target_arch = "x86_64")]
macro_rules! taps_fn {
    ($lanes:expr, $vec:ty, $set1:ident, $fmadd:ident, $loadu:ident, $store:ident, $feature:literal) => {
        /// [`super::TapsFn`] for this set: `out` (≤ 64 pixels) in `out.len() / L` accumulators.
        #[target_feature(enable = $feature)]
        pub(super) unsafe fn taps(kern: &[f32], k: usize, taps: &[f32], pw: usize, bias: f32, out: &mut [f32]) {
            match out.len().div_ceil($lanes) {
                0 => {}
                1 => taps_run::<1>(kern, k, taps, pw, bias, out),
                2 => taps_run::<2>(kern, k, taps, pw, bias, out),
                3 => taps_run::<3>(kern, k, taps, pw, bias, out),
                4 => taps_run::<4>(kern, k, taps, pw, bias, out),
                5 => taps_run::<5>(kern, k, taps, pw, bias, out),
                6 => taps_run::<6>(kern, k, taps, pw, bias, out),
                7 => taps_run::<7>(kern, k, taps, pw, bias, out),
                _ => taps_run::<8>(kern, k, taps, pw, bias, out),
            }
        }

        #[target_feature(enable = $feature)]
        fn taps_run<const V: usize>(kern: &[f32], k: usize, taps: &[f32], pw: usize, bias: f32, out: &mut [f32]) {
            // Every load below stays inside `taps`: rows ky < k, columns < k − 1 + L·V.
            assert!(taps.len() >= (k - 1) * pw + k - 1 + $lanes * V && out.len() <= $lanes * V);
            let mut acc: [$vec; V] = [$set1(bias); V];
            for ky in 0..k {
                let row = taps[ky * pw..].as_ptr();
                for kx in 0..k {
                    let wv = $set1(kern[ky * k + kx]);
                    for (i, a) in acc.iter_mut().enumerate() {
                        // SAFETY: in bounds by the assert above.
                        *a = $fmadd(wv, unsafe { $loadu(row.add(kx + $lanes * i)) }, *a);
                    }
                }
            }
            for (i, a) in acc.iter().enumerate() {
                let lanes = out.len().saturating_sub($lanes * i).min($lanes);
                // SAFETY: the store writes only the `lanes` floats of `out` from L·i on.
                unsafe { $store(out.as_mut_ptr().add($lanes * i), lanes, *a) };
            }
        }

        /// [`super::NormFn`] for this set.
        #[target_feature(enable = $feature)]
        pub(super) unsafe fn norm(
            norm: &super::ColumnNorm,
            base: *mut f32,
            stride: usize,
            n: usize,
            mean: &mut [f32],
            m2: &mut [f32],
        ) {
            // SAFETY: as the caller promised.
            unsafe { norm.apply(base, stride, n, mean, m2) }
        }
    };
}

/// AVX-512F: 16 lanes, masked stores.
#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    /// Stores the first `lanes` (≤ 16) floats of `v` at `p`.
    #[target_feature(enable = "avx512f")]
    unsafe fn store(p: *mut f32, lanes: usize, v: __m512) {
        let m: __mmask16 = ((1u32 << lanes) - 1) as u16;
        // SAFETY: the caller's `lanes` floats at `p` are writable; the mask covers only those.
        unsafe { _mm512_mask_storeu_ps(p, m, v) };
    }

    taps_fn!(
        16,
        __m512,
        _mm512_set1_ps,
        _mm512_fmadd_ps,
        _mm512_loadu_ps,
        store,
        "avx512f,fma"
    );
}

/// AVX2 + FMA: 8 lanes, masked stores through a lane mask.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    /// Stores the first `lanes` (≤ 8) floats of `v` at `p`.
    #[target_feature(enable = "avx2")]
    unsafe fn store(p: *mut f32, lanes: usize, v: __m256) {
        let idx = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let m = _mm256_cmpgt_epi32(_mm256_set1_epi32(lanes as i32), idx);
        // SAFETY: the caller's `lanes` floats at `p` are writable; the mask covers only those.
        unsafe { _mm256_maskstore_ps(p, m, v) };
    }

    taps_fn!(
        8,
        __m256,
        _mm256_set1_ps,
        _mm256_fmadd_ps,
        _mm256_loadu_ps,
        store,
        "avx2,fma"
    );
}
