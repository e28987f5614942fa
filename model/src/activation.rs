//! The activations of the networks, fast on the flex inference path: the exact (erf) GELU of the
//! ConvNeXt blocks and the tanh of the decoder heads, upscalers and condition codes.
//!
//! Why: burn-flex evaluates both with libm's scalar `erff` / `expm1f` / `tanhf` on one thread. GELU
//! was 480 ms of a 1,000 ms 32-channel block at 512×256 (16.8 M values after the first pointwise
//! layer; `--example block_parts`), tanh 15 % of the `small` config's frame (notes/model-perf.md).
//! Here both are branch-free polynomials in AVX-512 intrinsics where the CPU has it (the compiler's
//! own vectorisation of the scalar forms came out partly scalar), on rayon's threads: the erf by
//! Abramowitz & Stegun 7.1.26 (|error| ≤ 1.5e-7) with an exp by range reduction, the tanh a rational
//! minimax form in x². The flex device without autodiff, f32, takes them; ndarray and wgpu keep
//! burn's.
//!
//! Training (flex autodiff) takes the GELU too: burn's autodiff GELU evaluates libm's scalar erf in
//! the forward pass and erf and exp again in the backward, 27 % of a `small` training step (perf on
//! `drape train`, session 19). [`gelu`] there computes, outside the graph and in one vector pass,
//! `g = Φ(x) + x·φ(x)` (the derivative) and `c = x²·φ(x)`, and records only `x ⊙ g − c`: its value
//! is `x·Φ(x)` and its gradient `g`, exactly GELU's, for one multiply in the backward.

use burn::prelude::*;
use burn::tensor::activation;
use rayon::prelude::*;

use crate::backend::{flex_inference, flex_training};

/// `gelu(x) = x/2 · (1 + erf(x/√2))`, elementwise, any shape.
pub fn gelu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if flex_inference(&x) {
        return map_in_place(x, gelu_slice);
    }
    if flex_training(&x) {
        return gelu_tracked(x);
    }
    activation::gelu(x)
}

/// GELU on the autodiff device as `x ⊙ g − c` with `g`, `c` constants (module doc).
fn gelu_tracked<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let device = x.device();
    let shape = x.shape();
    let v = x
        .clone()
        .detach()
        .into_data()
        .try_into_vec::<f32>()
        .expect("checked f32 by the caller");
    let mut g = v;
    let mut c = vec![0.0f32; g.len()];
    g.par_chunks_mut(1 << 14)
        .zip(c.par_chunks_mut(1 << 14))
        .for_each(|(g, c)| gelu_parts_slice(g, c));
    let g = Tensor::<D>::from_data(TensorData::new(g, shape.clone()), &device);
    let c = Tensor::<D>::from_data(TensorData::new(c, shape), &device);
    x * g - c
}

/// In place over `v` (x in, `g` out) and into `c`: [`gelu_parts`] of each value, 16 lanes at a time
/// where the CPU has AVX-512.
pub fn gelu_parts_slice(v: &mut [f32], c: &mut [f32]) {
    assert_eq!(v.len(), c.len());
    #[cfg(target_arch = "x86_64")]
    if crate::backend::avx512_allowed() {
        // SAFETY: avx512_allowed() holds only where the CPU has avx512f.
        unsafe { avx512::gelu_parts_slice(v, c) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if crate::backend::avx2_allowed() {
        // SAFETY: avx2_allowed() holds only where the CPU has avx2 and fma.
        unsafe { avx2::gelu_parts_slice(v, c) };
        return;
    }
    for (x, c) in v.iter_mut().zip(c) {
        (*x, *c) = gelu_parts(*x);
    }
}

/// `(g, c)` of one value: `g = Φ(x) + x·φ(x)` = GELU′(x) and `c = x²·φ(x)`, so that `x·g − c` =
/// GELU(x). Beyond |x| = 10 the density terms are taken as 0 (φ(10) ≈ 8e−23; and ∞·0 would be NaN):
/// g is then 1 or 0, c 0. NaN gives NaN.
#[inline]
pub fn gelu_parts(x: f32) -> (f32, f32) {
    if x.abs() > 10.0 {
        return (if x > 0.0 { 1.0 } else { 0.0 }, 0.0);
    }
    let z = x * std::f32::consts::FRAC_1_SQRT_2;
    let cdf = 0.5 * (1.0 + erf(z));
    let pdf = exp_neg(-z * z) * INV_SQRT_2PI;
    let xp = x * pdf;
    (cdf + xp, x * xp)
}

/// 1/√(2π).
const INV_SQRT_2PI: f32 = 0.398_942_3;

/// `tanh(x)`, elementwise, any shape.
pub fn tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if !flex_inference(&x) {
        return x.tanh();
    }
    map_in_place(x, tanh_slice)
}

/// `f` over the tensor's values on rayon's threads; zero-copy when the tensor owns its buffer (a
/// layer's fresh output does).
fn map_in_place<const D: usize>(x: Tensor<D>, f: fn(&mut [f32])) -> Tensor<D> {
    let device = x.device();
    let shape = x.shape();
    let mut v = x.into_data().try_into_vec::<f32>().expect("checked f32 by the caller");
    v.par_chunks_mut(1 << 14).for_each(f);
    Tensor::from_data(TensorData::new(v, shape), &device)
}

/// Which function a slice map applies.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Gelu,
    Tanh,
}

/// [`tanh_f32`] over a slice, 16 lanes at a time where the CPU has AVX-512.
pub fn tanh_slice(v: &mut [f32]) {
    map_slice(v, Kind::Tanh)
}

/// [`gelu_f32`] over a slice, 16 lanes at a time where the CPU has AVX-512.
pub fn gelu_slice(v: &mut [f32]) {
    map_slice(v, Kind::Gelu)
}

fn map_slice(v: &mut [f32], kind: Kind) {
    #[cfg(target_arch = "x86_64")]
    if crate::backend::avx512_allowed() {
        // SAFETY: avx512_allowed() holds only where the CPU has avx512f.
        unsafe { avx512::map_slice(v, kind) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if crate::backend::avx2_allowed() {
        // SAFETY: avx2_allowed() holds only where the CPU has avx2 and fma.
        unsafe { avx2::map_slice(v, kind) };
        return;
    }
    let f = if kind == Kind::Tanh { tanh_f32 } else { gelu_f32 };
    v.iter_mut().for_each(|x| *x = f(*x));
}

/// tanh as `x·P(x²)/Q(x²)` (minimax, as in Eigen's float tanh) on |x| ≤ 7.9053 (beyond it tanh is ±1
/// in f32), and `x` itself below 4e-4 (where the rational form loses relative precision). NaN stays.
#[inline]
pub fn tanh_f32(x: f32) -> f32 {
    if x.abs() < TANH_TINY {
        return x;
    }
    let c = x.clamp(-TANH_CLAMP, TANH_CLAMP);
    let x2 = c * c;
    let mut p = TANH_P[0];
    for &k in &TANH_P[1..] {
        p = p * x2 + k;
    }
    let mut q = TANH_Q[0];
    for &k in &TANH_Q[1..] {
        q = q * x2 + k;
    }
    c * p / q
}

const TANH_TINY: f32 = 0.0004;
const TANH_CLAMP: f32 = 7.905_311;
/// Numerator coefficients of x¹³, x¹¹, …, x¹ (as polynomials in x², highest first).
const TANH_P: [f32; 7] = [
    -2.760_768_5e-16,
    2.000_188e-13,
    -8.604_672e-11,
    5.122_297e-8,
    1.485_722_4e-5,
    6.372_619_4e-4,
    4.893_524_6e-3,
];
/// Denominator coefficients of x⁶, x⁴, x², 1.
const TANH_Q: [f32; 4] = [1.198_258_4e-6, 1.185_347e-4, 2.268_434_7e-3, 4.893_525e-3];

/// The same polynomial in AVX-512 intrinsics. (Left to the compiler, [`gelu_f32`]'s NaN-aware
/// min/max, saturating float-to-int cast and copysign came out partly scalar: 12 ns a value on this
/// machine, 43 % of the fused block.)
#[cfg(target_arch = "x86_64")]
pub mod avx512 {
    use std::arch::x86_64::*;

    use super::Kind;

    /// `(1 + erf(x/√2), e^(−x²/2))` of 16 values (A&S 7.1.26 and a range-reduced exp, as the scalar
    /// forms); NaN lanes give finite values (`x` carries the NaN), beyond |x| = 10√2 the clamped ones.
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn two_cdf_and_gauss(x: __m512) -> (__m512, __m512) {
        let z = _mm512_mul_ps(x, _mm512_set1_ps(std::f32::consts::FRAC_1_SQRT_2));
        // min_ps returns its second operand for a NaN first, so `a` is finite and NaN rides on `x`.
        let a = _mm512_min_ps(_mm512_abs_ps(z), _mm512_set1_ps(10.0));
        let one = _mm512_set1_ps(1.0);
        let t = _mm512_div_ps(one, _mm512_fmadd_ps(_mm512_set1_ps(super::P), a, one));
        let mut poly = _mm512_set1_ps(super::A[4]);
        for &c in super::A[..4].iter().rev() {
            poly = _mm512_fmadd_ps(poly, t, _mm512_set1_ps(c));
        }
        poly = _mm512_mul_ps(poly, t);
        // e^(−a²) by range reduction: v = k·ln2 + r, e^r by Taylor, 2^k by scalef.
        let v = _mm512_max_ps(
            _mm512_mul_ps(_mm512_sub_ps(_mm512_setzero_ps(), a), a),
            _mm512_set1_ps(-87.0),
        );
        let k = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(_mm512_mul_ps(
            v,
            _mm512_set1_ps(std::f32::consts::LOG2_E),
        ));
        let r = _mm512_fnmadd_ps(k, _mm512_set1_ps(super::LN2_HI), v);
        let r = _mm512_fnmadd_ps(k, _mm512_set1_ps(super::LN2_LO), r);
        let mut e = _mm512_set1_ps(1.0 / 720.0);
        for c in [1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0] {
            e = _mm512_fmadd_ps(e, r, _mm512_set1_ps(c));
        }
        let ez = _mm512_scalef_ps(e, k); // e^(−a²)
        let pe = _mm512_mul_ps(poly, ez); // 1 − erf(|z|)
        // 1 + erf(z): 2 − pe for z ≥ 0, pe below (NaN: either, x carries it).
        let nonneg = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(x, _mm512_setzero_ps());
        (
            _mm512_mask_blend_ps(nonneg, pe, _mm512_sub_ps(_mm512_set1_ps(2.0), pe)),
            ez,
        )
    }

    /// GELU of 16 values; as [`super::gelu_f32`] (NaN stays NaN, +∞ gives +∞, below −10 gives 0).
    ///
    /// # Safety
    /// The CPU must have avx512f.
    #[target_feature(enable = "avx512f")]
    pub fn gelu16(x: __m512) -> __m512 {
        let (q, _) = two_cdf_and_gauss(x);
        let y = _mm512_mul_ps(_mm512_mul_ps(_mm512_set1_ps(0.5), x), q);
        // Below −10 the value is 0 (and −∞ · 0 would be NaN); NaN compares "not less" and stays.
        let keep = _mm512_cmp_ps_mask::<_CMP_NLT_UQ>(x, _mm512_set1_ps(-10.0));
        _mm512_maskz_mov_ps(keep, y)
    }

    /// `kind` over a slice in place, 16 values at a time (the tail masked). (An enum rather than a
    /// function pointer, so that the polynomial inlines into the loop.)
    ///
    /// # Safety
    /// The CPU must have avx512f.
    #[target_feature(enable = "avx512f")]
    pub fn map_slice(v: &mut [f32], kind: Kind) {
        let f = |x| if kind == Kind::Tanh { tanh16(x) } else { gelu16(x) };
        let mut chunks = v.chunks_exact_mut(16);
        for c in &mut chunks {
            // SAFETY: `c` is 16 floats.
            unsafe { _mm512_storeu_ps(c.as_mut_ptr(), f(_mm512_loadu_ps(c.as_ptr()))) };
        }
        let rest = chunks.into_remainder();
        if !rest.is_empty() {
            let m: __mmask16 = (1u32 << rest.len()) as u16 - 1;
            // SAFETY: the mask covers the `rest.len()` floats of `rest`.
            unsafe {
                let x = _mm512_maskz_loadu_ps(m, rest.as_ptr());
                _mm512_mask_storeu_ps(rest.as_mut_ptr(), m, f(x));
            }
        }
    }

    /// [`super::gelu_parts`] of 16 values: `(g, c)`.
    ///
    /// # Safety
    /// The CPU must have avx512f.
    #[target_feature(enable = "avx512f")]
    pub fn gelu_parts16(x: __m512) -> (__m512, __m512) {
        // e^(−x²/2) is also √(2π)·φ(x) for |x| ≤ 10√2.
        let (q, ez) = two_cdf_and_gauss(x);
        let one = _mm512_set1_ps(1.0);
        let nonneg = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(x, _mm512_setzero_ps());
        let cdf = _mm512_mul_ps(_mm512_set1_ps(0.5), q);
        let xp = _mm512_mul_ps(x, _mm512_mul_ps(ez, _mm512_set1_ps(super::INV_SQRT_2PI)));
        let g = _mm512_add_ps(cdf, xp);
        let c = _mm512_mul_ps(x, xp);
        // |x| > 10: g is 1 or 0 (the cdf's own value there), c is 0; NaN compares "not greater" and
        // keeps the NaN it carries.
        let far = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(_mm512_abs_ps(x), _mm512_set1_ps(10.0));
        let gfar = _mm512_mask_blend_ps(nonneg, _mm512_setzero_ps(), one);
        (
            _mm512_mask_blend_ps(far, g, gfar),
            _mm512_mask_blend_ps(far, c, _mm512_setzero_ps()),
        )
    }

    /// [`gelu_parts16`] over `v` (x in, g out) and into `c`, the tail masked.
    ///
    /// # Safety
    /// The CPU must have avx512f; `v` and `c` have the same length.
    #[target_feature(enable = "avx512f")]
    pub fn gelu_parts_slice(v: &mut [f32], c: &mut [f32]) {
        let mut i = 0;
        while i + 16 <= v.len() {
            // SAFETY: 16 floats of each slice from i.
            unsafe {
                let (g, cc) = gelu_parts16(_mm512_loadu_ps(v.as_ptr().add(i)));
                _mm512_storeu_ps(v.as_mut_ptr().add(i), g);
                _mm512_storeu_ps(c.as_mut_ptr().add(i), cc);
            }
            i += 16;
        }
        let n = v.len() - i;
        if n > 0 {
            let m: __mmask16 = (1u32 << n) as u16 - 1;
            // SAFETY: the mask covers the n floats left of each slice.
            unsafe {
                let (g, cc) = gelu_parts16(_mm512_maskz_loadu_ps(m, v.as_ptr().add(i)));
                _mm512_mask_storeu_ps(v.as_mut_ptr().add(i), m, g);
                _mm512_mask_storeu_ps(c.as_mut_ptr().add(i), m, cc);
            }
        }
    }

    /// tanh of 16 values; as [`super::tanh_f32`].
    ///
    /// # Safety
    /// The CPU must have avx512f.
    #[target_feature(enable = "avx512f")]
    pub fn tanh16(x: __m512) -> __m512 {
        let lim = _mm512_set1_ps(super::TANH_CLAMP);
        // min/max return their second operand for a NaN first: c is finite, NaN rides on `x` below.
        let c = _mm512_max_ps(_mm512_min_ps(x, lim), _mm512_sub_ps(_mm512_setzero_ps(), lim));
        let x2 = _mm512_mul_ps(c, c);
        let mut p = _mm512_set1_ps(super::TANH_P[0]);
        for &k in &super::TANH_P[1..] {
            p = _mm512_fmadd_ps(p, x2, _mm512_set1_ps(k));
        }
        let mut q = _mm512_set1_ps(super::TANH_Q[0]);
        for &k in &super::TANH_Q[1..] {
            q = _mm512_fmadd_ps(q, x2, _mm512_set1_ps(k));
        }
        let y = _mm512_div_ps(_mm512_mul_ps(c, p), q);
        // Tiny and NaN inputs pass through as themselves ("not greater or equal" is true for NaN).
        let pass = _mm512_cmp_ps_mask::<_CMP_NGE_UQ>(_mm512_abs_ps(x), _mm512_set1_ps(super::TANH_TINY));
        _mm512_mask_blend_ps(pass, y, x)
    }
}

/// The same three functions 8 lanes at a time in AVX2 + FMA, for CPUs without AVX-512 (most desktop
/// and laptop parts, AMD before Zen 4). AVX2 has no scalef, roundscale or mask registers: 2^k is
/// built in the exponent bits, the selects are blends on compare masks, and a tail shorter than 8
/// runs through a padded copy so that every value takes the same arithmetic.
#[cfg(target_arch = "x86_64")]
pub mod avx2 {
    use std::arch::x86_64::*;

    use super::Kind;

    /// `(1 − erf(a), e^(−a²))` for `a` in [0, 10] (A&S 7.1.26 and the range-reduced exp, as the
    /// scalar forms).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn erfc_and_gauss(a: __m256) -> (__m256, __m256) {
        let one = _mm256_set1_ps(1.0);
        let t = _mm256_div_ps(one, _mm256_fmadd_ps(_mm256_set1_ps(super::P), a, one));
        let mut poly = _mm256_set1_ps(super::A[4]);
        for &c in super::A[..4].iter().rev() {
            poly = _mm256_fmadd_ps(poly, t, _mm256_set1_ps(c));
        }
        poly = _mm256_mul_ps(poly, t);
        let v = _mm256_max_ps(
            _mm256_mul_ps(_mm256_sub_ps(_mm256_setzero_ps(), a), a),
            _mm256_set1_ps(-87.0),
        );
        let k = _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(_mm256_mul_ps(
            v,
            _mm256_set1_ps(std::f32::consts::LOG2_E),
        ));
        let r = _mm256_fnmadd_ps(k, _mm256_set1_ps(super::LN2_HI), v);
        let r = _mm256_fnmadd_ps(k, _mm256_set1_ps(super::LN2_LO), r);
        let mut e = _mm256_set1_ps(1.0 / 720.0);
        for c in [1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0] {
            e = _mm256_fmadd_ps(e, r, _mm256_set1_ps(c));
        }
        // 2^k for k in [−126, 0]: (k + 127) << 23 is its bit pattern.
        let bits = _mm256_slli_epi32::<23>(_mm256_add_epi32(_mm256_cvtps_epi32(k), _mm256_set1_epi32(127)));
        let ez = _mm256_mul_ps(e, _mm256_castsi256_ps(bits));
        (_mm256_mul_ps(poly, ez), ez)
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn abs(x: __m256) -> __m256 {
        _mm256_and_ps(x, _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff)))
    }

    /// `1 + erf(x/√2)` (NaN lanes: finite; `x` carries the NaN) and `e^(−x²/2)`.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn two_cdf_and_gauss(x: __m256) -> (__m256, __m256) {
        let z = _mm256_mul_ps(x, _mm256_set1_ps(std::f32::consts::FRAC_1_SQRT_2));
        // min returns its second operand for a NaN first, so `a` is finite.
        let a = _mm256_min_ps(abs(z), _mm256_set1_ps(10.0));
        let (pe, ez) = erfc_and_gauss(a);
        let nonneg = _mm256_cmp_ps::<_CMP_GE_OQ>(x, _mm256_setzero_ps());
        (_mm256_blendv_ps(pe, _mm256_sub_ps(_mm256_set1_ps(2.0), pe), nonneg), ez)
    }

    /// GELU of 8 values; as [`super::gelu_f32`].
    ///
    /// # Safety
    /// The CPU must have avx2 and fma.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub fn gelu8(x: __m256) -> __m256 {
        let (q, _) = two_cdf_and_gauss(x);
        let y = _mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(0.5), x), q);
        // Below −10 the value is 0; NaN compares "not less" and stays.
        _mm256_and_ps(y, _mm256_cmp_ps::<_CMP_NLT_UQ>(x, _mm256_set1_ps(-10.0)))
    }

    /// tanh of 8 values; as [`super::tanh_f32`].
    ///
    /// # Safety
    /// The CPU must have avx2 and fma.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub fn tanh8(x: __m256) -> __m256 {
        let lim = _mm256_set1_ps(super::TANH_CLAMP);
        let c = _mm256_max_ps(_mm256_min_ps(x, lim), _mm256_sub_ps(_mm256_setzero_ps(), lim));
        let x2 = _mm256_mul_ps(c, c);
        let mut p = _mm256_set1_ps(super::TANH_P[0]);
        for &k in &super::TANH_P[1..] {
            p = _mm256_fmadd_ps(p, x2, _mm256_set1_ps(k));
        }
        let mut q = _mm256_set1_ps(super::TANH_Q[0]);
        for &k in &super::TANH_Q[1..] {
            q = _mm256_fmadd_ps(q, x2, _mm256_set1_ps(k));
        }
        let y = _mm256_div_ps(_mm256_mul_ps(c, p), q);
        let pass = _mm256_cmp_ps::<_CMP_NGE_UQ>(abs(x), _mm256_set1_ps(super::TANH_TINY));
        _mm256_blendv_ps(y, x, pass)
    }

    /// [`super::gelu_parts`] of 8 values: `(g, c)`.
    ///
    /// # Safety
    /// The CPU must have avx2 and fma.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub fn gelu_parts8(x: __m256) -> (__m256, __m256) {
        let (q, ez) = two_cdf_and_gauss(x);
        let cdf = _mm256_mul_ps(_mm256_set1_ps(0.5), q);
        let xp = _mm256_mul_ps(x, _mm256_mul_ps(ez, _mm256_set1_ps(super::INV_SQRT_2PI)));
        let g = _mm256_add_ps(cdf, xp);
        let c = _mm256_mul_ps(x, xp);
        let far = _mm256_cmp_ps::<_CMP_GT_OQ>(abs(x), _mm256_set1_ps(10.0));
        let nonneg = _mm256_cmp_ps::<_CMP_GE_OQ>(x, _mm256_setzero_ps());
        let gfar = _mm256_and_ps(nonneg, _mm256_set1_ps(1.0));
        (_mm256_blendv_ps(g, gfar, far), _mm256_andnot_ps(far, c))
    }

    /// `kind` over a slice in place.
    ///
    /// # Safety
    /// The CPU must have avx2 and fma.
    #[target_feature(enable = "avx2,fma")]
    pub fn map_slice(v: &mut [f32], kind: Kind) {
        let f = |x| if kind == Kind::Tanh { tanh8(x) } else { gelu8(x) };
        let mut chunks = v.chunks_exact_mut(8);
        for c in &mut chunks {
            // SAFETY: `c` is 8 floats.
            unsafe { _mm256_storeu_ps(c.as_mut_ptr(), f(_mm256_loadu_ps(c.as_ptr()))) };
        }
        let rest = chunks.into_remainder();
        if !rest.is_empty() {
            let mut pad = [0.0f32; 8];
            pad[..rest.len()].copy_from_slice(rest);
            // SAFETY: `pad` is 8 floats.
            unsafe { _mm256_storeu_ps(pad.as_mut_ptr(), f(_mm256_loadu_ps(pad.as_ptr()))) };
            rest.copy_from_slice(&pad[..rest.len()]);
        }
    }

    /// [`gelu_parts8`] over `v` (x in, g out) and into `c`.
    ///
    /// # Safety
    /// The CPU must have avx2 and fma; `v` and `c` have the same length.
    #[target_feature(enable = "avx2,fma")]
    pub fn gelu_parts_slice(v: &mut [f32], c: &mut [f32]) {
        let n8 = v.len() / 8 * 8;
        for i in (0..n8).step_by(8) {
            // SAFETY: 8 floats of each slice from i.
            unsafe {
                let (g, cc) = gelu_parts8(_mm256_loadu_ps(v.as_ptr().add(i)));
                _mm256_storeu_ps(v.as_mut_ptr().add(i), g);
                _mm256_storeu_ps(c.as_mut_ptr().add(i), cc);
            }
        }
        let n = v.len() - n8;
        if n > 0 {
            let (mut pg, mut pc) = ([0.0f32; 8], [0.0f32; 8]);
            pg[..n].copy_from_slice(&v[n8..]);
            // SAFETY: both pads are 8 floats.
            unsafe {
                let (g, cc) = gelu_parts8(_mm256_loadu_ps(pg.as_ptr()));
                _mm256_storeu_ps(pg.as_mut_ptr(), g);
                _mm256_storeu_ps(pc.as_mut_ptr(), cc);
            }
            v[n8..].copy_from_slice(&pg[..n]);
            c[n8..].copy_from_slice(&pc[..n]);
        }
    }
}

/// One value; NaN stays NaN, ±∞ give +∞ and 0.
#[inline]
pub fn gelu_f32(x: f32) -> f32 {
    let e = erf(x * std::f32::consts::FRAC_1_SQRT_2);
    // Below −10, 1 + erf underflows to 0 (and −∞·0 would be NaN); the true value is > −1e−20.
    if x < -10.0 { 0.0 } else { 0.5 * x * (1.0 + e) }
}

/// A&S 7.1.26's constants: `t = 1/(1 + P·|z|)`, `erfc |z| ≈ t·(A₀ + A₁t + … + A₄t⁴)·e^(−z²)`.
const P: f32 = 0.327_591_1;
const A: [f32; 5] = [0.254_829_6, -0.284_496_74, 1.421_413_7, -1.453_152_1, 1.061_405_4];
/// ln 2 in two parts, the first with trailing zero bits so that k·LN2_HI is exact.
const LN2_HI: f32 = 0.693_145_75;
const LN2_LO: f32 = 1.428_606_8e-6;

/// erf by A&S 7.1.26: `1 − t·P(t)·exp(−z²)`, `t = 1/(1 + p·|z|)`, odd in z.
#[inline]
fn erf(z: f32) -> f32 {
    let a = z.abs().min(10.0); // erf(10) = 1 in f32; keeps exp's argument in range
    let t = 1.0 / (1.0 + P * a);
    let poly = t * (A[0] + t * (A[1] + t * (A[2] + t * (A[3] + t * A[4]))));
    let y = 1.0 - poly * exp_neg(-a * a);
    y.copysign(z)
}

/// e^v for v in [−100, 0] (branch-free, so that it vectorises): v = k·ln2 + r with |r| ≤ ln2/2,
/// e^r by its degree-6 Taylor polynomial (relative error < 2e-7), 2^k by the exponent bits.
#[inline]
fn exp_neg(v: f32) -> f32 {
    const ROUND: f32 = 12_582_912.0; // 1.5·2^23: adding it rounds to an integer
    let v = v.max(-87.0); // e^−87 ≈ 1.6e−38, the smallest normal scale reachable below
    let k = (v * std::f32::consts::LOG2_E + ROUND) - ROUND;
    let r = (v - k * LN2_HI) - k * LN2_LO;
    let p = 1.0 + r * (1.0 + r * (0.5 + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r / 720.0)))));
    p * f32::from_bits(((k as i32 + 127) as u32) << 23)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{device, rand_tensor, to_vec};

    /// erf in f64, independent of the polynomial above: its Taylor series below |z| = 3, the
    /// continued fraction of erfc above.
    fn erf_ref(z: f64) -> f64 {
        let a = z.abs();
        let v = if a < 3.0 {
            // erf z = 2/√π Σ (−1)^n z^(2n+1) / (n! (2n+1))
            let (mut term, mut sum, mut n) = (a, a, 0.0);
            while term.abs() > 1e-17 {
                n += 1.0;
                term *= -a * a / n;
                sum += term / (2.0 * n + 1.0);
            }
            sum * 2.0 / std::f64::consts::PI.sqrt()
        } else {
            // erfc z = exp(−z²)/√π · 1/(z + (1/2)/(z + 1/(z + (3/2)/(z + …)))), 60 levels deep
            let mut f = a;
            for k in (1..60).rev() {
                f = a + (k as f64 / 2.0) / f;
            }
            1.0 - (-a * a).exp() / std::f64::consts::PI.sqrt() / f
        };
        v.copysign(z)
    }

    #[test]
    fn matches_an_f64_reference_over_the_whole_range() {
        let mut worst = 0.0f64;
        for i in -200_000..=200_000 {
            let x = i as f32 * 1e-4; // −20 … 20 in steps of 1e−4
            let want = 0.5 * x as f64 * (1.0 + erf_ref(x as f64 / std::f64::consts::SQRT_2));
            let got = gelu_f32(x) as f64;
            let err = (got - want).abs() / (1.0 + want.abs());
            worst = worst.max(err);
        }
        assert!(worst < 5e-7, "worst error {worst}");
        assert_eq!(gelu_f32(f32::INFINITY), f32::INFINITY);
        assert_eq!(gelu_f32(f32::NEG_INFINITY), 0.0);
        assert!(gelu_f32(f32::NAN).is_nan());
        assert_eq!(gelu_f32(0.0), 0.0);
    }

    #[test]
    #[cfg_attr(
        not(host_avx512),
        ignore = "needs AVX-512F (the AVX2 forms: the_avx2_forms_match_the_scalar_ones)"
    )]
    fn the_vector_path_matches_the_scalar_one() {
        // −20 … 20 plus the special values, 16 lanes and a partial tail.
        let mut v: Vec<f32> = (-200_000..=200_000).map(|i| i as f32 * 1e-4).collect();
        v.extend([
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            0.0,
            -0.0,
            -10.0,
            -10.5,
            1e-30,
        ]);
        let want: Vec<f32> = v.iter().map(|&x| gelu_f32(x)).collect();
        let mut got = v.clone();
        gelu_slice(&mut got);
        for ((g, w), x) in got.iter().zip(&want).zip(&v) {
            let ok = g == w || (g.is_nan() && w.is_nan()) || (g - w).abs() <= 2e-7 * (1.0 + w.abs());
            assert!(ok, "gelu({x}): vector {g}, scalar {w}");
        }
    }

    #[test]
    fn gelu_parts_match_an_f64_reference_and_recompose_gelu() {
        let inv_sqrt_2pi = 1.0 / (2.0 * std::f64::consts::PI).sqrt();
        let (mut worst_g, mut worst_c, mut worst_y) = (0.0f64, 0.0f64, 0.0f64);
        for i in -150_000..=150_000 {
            let x = i as f32 * 1e-4; // −15 … 15
            let xf = x as f64;
            let cdf = 0.5 * (1.0 + erf_ref(xf / std::f64::consts::SQRT_2));
            let pdf = (-0.5 * xf * xf).exp() * inv_sqrt_2pi;
            let (g, c) = gelu_parts(x);
            worst_g = worst_g.max((g as f64 - (cdf + xf * pdf)).abs());
            worst_c = worst_c.max((c as f64 - xf * xf * pdf).abs());
            let y = x as f64 * g as f64 - c as f64;
            worst_y = worst_y.max((y - xf * cdf).abs() / (1.0 + (xf * cdf).abs()));
        }
        assert!(
            worst_g < 1e-6 && worst_c < 1e-6 && worst_y < 1e-6,
            "g {worst_g}, c {worst_c}, x·g − c {worst_y}"
        );
        assert_eq!(gelu_parts(f32::INFINITY), (1.0, 0.0));
        assert_eq!(gelu_parts(f32::NEG_INFINITY), (0.0, 0.0));
        let (g, c) = gelu_parts(f32::NAN);
        assert!(g.is_nan() && c.is_nan());
    }

    #[test]
    #[cfg_attr(
        not(host_avx512),
        ignore = "needs AVX-512F (the AVX2 forms: the_avx2_forms_match_the_scalar_ones)"
    )]
    fn the_vector_gelu_parts_match_the_scalar_ones() {
        let mut v: Vec<f32> = (-150_000..=150_001).map(|i| i as f32 * 1e-4).collect();
        v.extend([
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            0.0,
            -0.0,
            10.0,
            -10.0,
            10.5,
            -10.5,
        ]);
        let mut g = v.clone();
        let mut c = vec![0.0; v.len()];
        gelu_parts_slice(&mut g, &mut c);
        for (i, &x) in v.iter().enumerate() {
            let (wg, wc) = gelu_parts(x);
            for (name, got, want) in [("g", g[i], wg), ("c", c[i], wc)] {
                let ok =
                    got == want || (got.is_nan() && want.is_nan()) || (got - want).abs() <= 3e-7 * (1.0 + want.abs());
                assert!(ok, "{name}({x}): vector {got}, scalar {want}");
            }
        }
    }

    /// The AVX2 forms against the scalar ones, lane by lane, over the whole range and the special
    /// values (on any x86-64 CPU with AVX2 + FMA, whichever path the process chose).
    #[test]
    #[cfg(target_arch = "x86_64")]
    #[cfg_attr(not(host_avx2), ignore = "needs AVX2 + FMA, which this CPU lacks")]
    fn the_avx2_forms_match_the_scalar_ones() {
        assert!(
            is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
            "the build machine had AVX2 + FMA; this one has not"
        );
        let mut v: Vec<f32> = (-200_000..=200_003).map(|i| i as f32 * 1e-4).collect();
        v.extend([
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            0.0,
            -0.0,
            10.0,
            -10.0,
            10.5,
            -10.5,
            1e-30,
            -3e-4,
            5e-4,
            -1e6,
        ]);
        let close = |got: f32, want: f32, tol: f32| {
            got == want || (got.is_nan() && want.is_nan()) || (got - want).abs() <= tol * (1.0 + want.abs())
        };
        for kind in [Kind::Gelu, Kind::Tanh] {
            let mut got = v.clone();
            // SAFETY: avx2 and fma checked above.
            unsafe { avx2::map_slice(&mut got, kind) };
            let name = if kind == Kind::Tanh { "tanh" } else { "gelu" };
            for (&x, &g) in v.iter().zip(&got) {
                let want = if kind == Kind::Tanh { tanh_f32(x) } else { gelu_f32(x) };
                assert!(close(g, want, 3e-7), "{name}({x}): avx2 {g}, scalar {want}");
            }
        }
        let mut g = v.clone();
        let mut c = vec![0.0; v.len()];
        // SAFETY: avx2 and fma checked above.
        unsafe { avx2::gelu_parts_slice(&mut g, &mut c) };
        for (i, &x) in v.iter().enumerate() {
            let (wg, wc) = gelu_parts(x);
            assert!(
                close(g[i], wg, 3e-7) && close(c[i], wc, 3e-7),
                "parts({x}): avx2 ({}, {}), scalar ({wg}, {wc})",
                g[i],
                c[i]
            );
        }
    }

    #[test]
    fn training_gelu_has_burns_value_and_gradient() {
        let dev = device().autodiff();
        let x = (rand_tensor([2, 3, 17, 9], 21, &dev) * 7.0).require_grad();
        assert!(flex_training(&x), "the test must run the training path, not burn's");
        let r = rand_tensor([2, 3, 17, 9], 22, &dev);
        let run = |f: fn(Tensor<4>) -> Tensor<4>| {
            let y = f(x.clone());
            let grads = (y.clone() * r.clone()).sum().backward();
            (to_vec(y.detach()), to_vec(x.grad(&grads).expect("input grad")))
        };
        let (y, gx) = run(gelu);
        let (want_y, want_gx) = run(activation::gelu);
        let worst = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(worst(&y, &want_y) < 3e-6, "value: {}", worst(&y, &want_y));
        assert!(worst(&gx, &want_gx) < 3e-6, "gradient: {}", worst(&gx, &want_gx));
    }

    #[test]
    fn tanh_matches_the_library_over_the_whole_range() {
        let mut v: Vec<f32> = (-120_000..=120_000).map(|i| i as f32 * 1e-4).collect();
        v.extend([
            1e-30,
            -3e-4,
            5e-4,
            20.0,
            -1e6,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ]);
        let mut fast = v.clone();
        tanh_slice(&mut fast);
        for (&x, &g) in v.iter().zip(&fast) {
            let want = (x as f64).tanh();
            let scalar = tanh_f32(x);
            if x.is_nan() {
                assert!(g.is_nan() && scalar.is_nan(), "tanh(NaN)");
                continue;
            }
            for (name, got) in [("vector", g), ("scalar", scalar)] {
                let err = (got as f64 - want).abs() / want.abs().max(1e-30);
                assert!(err < 1e-6, "{name} tanh({x}) = {got}, want {want}");
            }
        }
    }

    #[test]
    fn the_flex_path_agrees_with_burn() {
        type Activation = fn(Tensor<4>) -> Tensor<4>;
        let cases: [(&str, Activation, Activation, f32); 2] = [
            ("tanh", tanh, |x| x.tanh(), 1e-6),
            ("gelu", gelu, activation::gelu, 2e-6),
        ];
        let dev = device();
        for (name, fast, burns, tol) in cases {
            let x = rand_tensor([3, 5, 7, 11], 4, &dev) * 6.0;
            let got = to_vec(fast(x.clone()));
            let want = to_vec(burns(x));
            let worst = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(worst < tol, "{name}: max |fast − burn| = {worst}");
        }
    }
}
