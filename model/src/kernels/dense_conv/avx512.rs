//! The direct convolution's AVX-512 microkernel, for CPUs that have it (runtime-detected): an
//! `MR × 32` block of the output in 16 zmm accumulators, FMA-bound at 16 FMAs per 2 loads + 8
//! broadcasts (the driver: [`super::direct`]).

use std::arch::x86_64::*;

use super::ConvShape;

/// Output channels per microkernel (broadcast weights).
pub(crate) const MR: usize = 8;
/// Output pixels per microkernel (two zmm of 16 floats).
pub(crate) const NR: usize = 32;

/// Whether it runs: `backend::kernel_path` chose AVX-512, which it does only where the CPU has avx512f.
pub(crate) fn available() -> bool {
    crate::backend::avx512_allowed()
}

/// The convolution (same contract as `super::conv2d_f32`). Panics unless [`available`].
pub(crate) fn conv2d(x: &[f32], weight: &[f32], bias: Option<&[f32]>, s: &ConvShape) -> Vec<f32> {
    assert!(available(), "the AVX-512 path needs avx512f");
    // SAFETY: `kernel` reads `MR` weights per tap and `NR` floats per tap offset, and writes `lanes`
    // rows of `cols` floats, as `direct` requires; avx512f checked above.
    unsafe { super::direct::conv2d::<MR, NR>(x, weight, bias, s, kernel) }
}

/// `c[i][j] (+)= Σ_r a[r][i] · b[offsets[r] + j]` for `i < lanes`, `j < cols`; starts from `init`
/// (the bias) when given, else accumulates onto `c`. `c` rows are `c_rs` floats apart.
#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn kernel(
    a: &[f32],
    offsets: &[u32],
    b: *const f32,
    c: *mut f32,
    c_rs: usize,
    lanes: usize,
    cols: usize,
    init: Option<&[f32]>,
) {
    let mask_lo: __mmask16 = if cols >= 16 { 0xffff } else { (1u32 << cols) as u16 - 1 };
    let mask_hi: __mmask16 = if cols >= 32 {
        0xffff
    } else if cols > 16 {
        (1u32 << (cols - 16)) as u16 - 1
    } else {
        0
    };
    let mut acc = [[_mm512_setzero_ps(); 2]; MR];
    for (i, row) in acc.iter_mut().enumerate().take(lanes) {
        match init {
            Some(bias) => {
                row[0] = _mm512_set1_ps(bias[i]);
                row[1] = row[0];
            }
            None => unsafe {
                let ci = c.add(i * c_rs);
                row[0] = _mm512_maskz_loadu_ps(mask_lo, ci);
                row[1] = _mm512_maskz_loadu_ps(mask_hi, ci.add(16));
            },
        }
    }
    for (ar, &off) in a.chunks_exact(MR).zip(offsets) {
        unsafe {
            let bp = b.add(off as usize);
            let b0 = _mm512_loadu_ps(bp);
            let b1 = _mm512_loadu_ps(bp.add(16));
            for (row, &ai) in acc.iter_mut().zip(ar) {
                let ai = _mm512_set1_ps(ai);
                row[0] = _mm512_fmadd_ps(ai, b0, row[0]);
                row[1] = _mm512_fmadd_ps(ai, b1, row[1]);
            }
        }
    }
    for (i, row) in acc.iter().enumerate().take(lanes) {
        unsafe {
            let ci = c.add(i * c_rs);
            _mm512_mask_storeu_ps(ci, mask_lo, row[0]);
            _mm512_mask_storeu_ps(ci.add(16), mask_hi, row[1]);
        }
    }
}
