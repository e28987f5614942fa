//! The direct convolution's driver, shared by the microkernels of each instruction set ([`super::avx512`],
//! [`super::avx2`]).
//!
//! No im2col: a tile of `NR` consecutive output pixels of one row reads, for each weight tap
//! `r = (ci, ky, kx)`, the `NR` consecutive input pixels of the zero-padded image at a fixed offset,
//! so the "B" operand is the padded image itself. The weights are packed once per call into panels of
//! `MR` output channels (`[panel][r][MR]`), broadcast one by one; the microkernel keeps an `MR × NR`
//! block of the output in registers over a block of taps ([`CI_BLOCK`] input channels).
//!
//! Blocking (32 KiB L1d, 1 MiB L2 per core): threads take groups of [`ROWS`] output rows; within a
//! group the output block (Cout × ROWS × Wo) stays in L2 while the channel blocks stream through it,
//! and one weight panel (MR × 25·CI_BLOCK floats, 12.8 KiB at k5 for MR = 8) stays in L1 across the
//! group's tiles.

use rayon::prelude::*;

use super::{ConvShape, Kernel, Out};

/// Input channels per block of taps.
const CI_BLOCK: usize = 32;
/// Output rows per thread task.
const ROWS: usize = 4;

/// The convolution (same contract as `super::conv2d_f32`) on the microkernel `kernel`, which keeps an
/// `MR × NR` block of the output (module doc).
///
/// # Safety
/// The CPU must run `kernel`; `kernel` must compute `c[i][j] (+)= Σ_r a[r][i] · b[offsets[r] + j]`
/// for `i < lanes`, `j < cols` over `a` packed `[r][MR]`, reading at most `NR` floats from each
/// `b + offsets[r]` and writing only those `lanes` rows of `cols` floats of `c` (rows `c_rs` apart).
pub(crate) unsafe fn conv2d<const MR: usize, const NR: usize>(
    x: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
    s: &ConvShape,
    kernel: Kernel,
) -> Vec<f32> {
    let [top, bottom, left, right] = s.pad;
    let (hp, wp) = (s.h + top + bottom, s.w + left + right);
    assert!(s.kh <= hp && s.kw <= wp, "kernel larger than the padded image: {s:?}");
    let [ho, wo] = s.out_hw();
    let taps = s.kh * s.kw;
    let k = s.cin * taps;
    assert_eq!(x.len(), s.batch * s.cin * s.h * s.w, "input size for {s:?}");
    assert_eq!(weight.len(), s.cout * k, "weight size for {s:?}");
    assert!(bias.is_none_or(|b| b.len() == s.cout), "bias size for {s:?}");
    assert!(
        s.cin * hp * wp + NR < u32::MAX as usize,
        "image too large for u32 tap offsets: {s:?}"
    );
    let mut out = vec![0.0f32; s.batch * s.cout * ho * wo];
    if out.is_empty() {
        return out;
    }
    // Weights packed as [panel][r][MR], rows past Cout zero.
    let panels = s.cout.div_ceil(MR);
    let mut packed = vec![0.0f32; panels * k * MR];
    for co in 0..s.cout {
        let (panel, lane) = (co / MR, co % MR);
        for r in 0..k {
            packed[(panel * k + r) * MR + lane] = weight[co * k + r];
        }
    }
    // Offset of tap r in the padded image, relative to the output pixel's top-left input pixel.
    let offsets: Vec<u32> = (0..k)
        .map(|r| {
            let (ci, ky, kx) = (r / taps, r / s.kw % s.kh, r % s.kw);
            ((ci * hp + ky) * wp + kx) as u32
        })
        .collect();
    // The padded image, with NR floats of slack so the last tile of a row may read past its end.
    let mut xp = vec![0.0f32; s.cin * hp * wp + NR];
    let zero_bias = vec![0.0f32; s.cout];
    let bias = bias.unwrap_or(&zero_bias);
    for b in 0..s.batch {
        let image = &x[b * s.cin * s.h * s.w..][..s.cin * s.h * s.w];
        xp.par_chunks_mut(hp * wp)
            .take(s.cin)
            .enumerate()
            .for_each(|(ci, plane)| {
                for y in 0..s.h {
                    let src = &image[(ci * s.h + y) * s.w..][..s.w];
                    plane[(y + top) * wp + left..][..s.w].copy_from_slice(src);
                }
            });
        let base = Out(out[b * s.cout * ho * wo..].as_mut_ptr());
        let (xp, packed, offsets) = (&xp, &packed, &offsets);
        (0..ho.div_ceil(ROWS)).into_par_iter().for_each(|group| {
            let rows = group * ROWS..((group + 1) * ROWS).min(ho);
            for c0 in (0..s.cin).step_by(CI_BLOCK) {
                let c1 = (c0 + CI_BLOCK).min(s.cin);
                let (r0, r1) = (c0 * taps, c1 * taps);
                for panel in 0..panels {
                    let lanes = MR.min(s.cout - panel * MR);
                    let a = &packed[(panel * k + r0) * MR..(panel * k + r1) * MR];
                    for y in rows.clone() {
                        for x0 in (0..wo).step_by(NR) {
                            let cols = NR.min(wo - x0);
                            // SAFETY: (with the caller's promise about `kernel`) the tile's reads stay inside `xp` (offsets < Cin·Hp·Wp minus
                            // the tile's origin; NR floats of slack at the end) and its writes are
                            // `lanes` rows of `cols` floats inside this batch item's output rows
                            // `rows`, which no other task writes.
                            unsafe {
                                let c = base.at((panel * MR * ho + y) * wo + x0);
                                kernel(
                                    a,
                                    &offsets[r0..r1],
                                    xp.as_ptr().add(y * wp + x0),
                                    c,
                                    ho * wo,
                                    lanes,
                                    cols,
                                    (c0 == 0).then(|| &bias[panel * MR..panel * MR + lanes]),
                                );
                            }
                        }
                    }
                }
            }
        });
    }
    out
}
