//! The direct convolution's AVX2 + FMA microkernel, for CPUs without AVX-512 (the driver:
//! [`super::direct`]): an `MR × 16` block of the output in 12 ymm accumulators, with two loads and
//! one broadcast live, 15 of the 16 ymm registers (AVX2 has 16, not AVX-512's 32, hence 6 × 16
//! rather than 8 × 32). Partial tiles load and store through lane masks.

use std::arch::x86_64::*;

use super::ConvShape;

/// Output channels per microkernel (broadcast weights).
pub(crate) const MR: usize = 6;
/// Output pixels per microkernel (two ymm of 8 floats).
pub(crate) const NR: usize = 16;

/// Whether it runs: `backend::kernel_path` chose AVX2, which it does only where the CPU has avx2 and
/// fma.
pub(crate) fn available() -> bool {
    crate::backend::avx2_allowed()
}

/// The convolution (same contract as `super::conv2d_f32`). Panics unless [`available`].
pub(crate) fn conv2d(x: &[f32], weight: &[f32], bias: Option<&[f32]>, s: &ConvShape) -> Vec<f32> {
    assert!(available(), "the AVX2 path needs avx2 and fma");
    // SAFETY: `kernel` reads `MR` weights per tap and `NR` floats per tap offset, and writes `lanes`
    // rows of `cols` floats, as `direct` requires; avx2 and fma checked above.
    unsafe { super::direct::conv2d::<MR, NR>(x, weight, bias, s, kernel) }
}

/// Lane mask (all bits set in lanes `< n`) for the 8 lanes of a ymm.
#[inline]
#[target_feature(enable = "avx2")]
fn lanes_below(n: usize) -> __m256i {
    let idx = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    _mm256_cmpgt_epi32(_mm256_set1_epi32(n.min(8) as i32), idx)
}

/// `c[i][j] (+)= Σ_r a[r][i] · b[offsets[r] + j]` for `i < lanes`, `j < cols`; starts from `init`
/// (the bias) when given, else accumulates onto `c`. `c` rows are `c_rs` floats apart.
///
/// # Safety
/// The CPU must have avx2 and fma; `a` holds `MR` floats per offset; each `b + offsets[r]` has `NR`
/// readable floats; `c` has `lanes` rows of `cols ≤ NR` writable floats.
#[target_feature(enable = "avx2,fma")]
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
    let mask_lo = lanes_below(cols);
    let mask_hi = lanes_below(cols.saturating_sub(8));
    let mut acc = [[_mm256_setzero_ps(); 2]; MR];
    for (i, row) in acc.iter_mut().enumerate().take(lanes) {
        match init {
            Some(bias) => {
                row[0] = _mm256_set1_ps(bias[i]);
                row[1] = row[0];
            }
            None => unsafe {
                let ci = c.add(i * c_rs);
                row[0] = _mm256_maskload_ps(ci, mask_lo);
                row[1] = _mm256_maskload_ps(ci.add(8), mask_hi);
            },
        }
    }
    for (ar, &off) in a.chunks_exact(MR).zip(offsets) {
        unsafe {
            let bp = b.add(off as usize);
            let b0 = _mm256_loadu_ps(bp);
            let b1 = _mm256_loadu_ps(bp.add(8));
            for (row, &ai) in acc.iter_mut().zip(ar) {
                let ai = _mm256_set1_ps(ai);
                row[0] = _mm256_fmadd_ps(ai, b0, row[0]);
                row[1] = _mm256_fmadd_ps(ai, b1, row[1]);
            }
        }
    }
    for (i, row) in acc.iter().enumerate().take(lanes) {
        unsafe {
            let ci = c.add(i * c_rs);
            _mm256_maskstore_ps(ci, mask_lo, row[0]);
            _mm256_maskstore_ps(ci.add(8), mask_hi, row[1]);
        }
    }
}
