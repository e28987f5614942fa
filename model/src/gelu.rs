//! The exact (erf) GELU of the ConvNeXt blocks, fast on the flex inference path.
//!
//! Why: burn-flex computes GELU with libm's scalar `erff` on one thread; on the VAE_norm decoder's
//! 32-channel blocks at 512×256 (16.8 M values after the first pointwise layer) that is 480 ms of a
//! 1,000 ms block (`--example block_parts`, notes/model-perf.md). Here the erf is a branch-free
//! polynomial (Abramowitz & Stegun 7.1.26, |error| ≤ 1.5e-7, with an exp by range reduction) that
//! the compiler vectorises, on rayon's threads. The flex device without autodiff, f32, takes it;
//! everything else (training, ndarray, wgpu) keeps burn's `gelu`.

use burn::prelude::*;
use burn::tensor::activation;
use rayon::prelude::*;

use crate::backend::flex_inference;

/// `gelu(x) = x/2 · (1 + erf(x/√2))`, elementwise, any shape.
pub fn gelu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if !flex_inference(&x) {
        return activation::gelu(x);
    }
    let device = x.device();
    let shape = x.shape();
    // Zero-copy when the tensor owns its buffer (a layer's fresh output does).
    let mut v = x.into_data().try_into_vec::<f32>().expect("checked f32 above");
    v.par_chunks_mut(1 << 14).for_each(gelu_slice);
    Tensor::from_data(TensorData::new(v, shape), &device)
}

/// [`gelu_f32`] over a slice, 16 lanes at a time where the CPU has AVX-512 (the build targets plain
/// x86-64, whose SSE2 would give 4).
fn gelu_slice(v: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has avx512f (checked above).
        unsafe { gelu_slice_avx512(v) };
        return;
    }
    v.iter_mut().for_each(|x| *x = gelu_f32(*x));
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn gelu_slice_avx512(v: &mut [f32]) {
    v.iter_mut().for_each(|x| *x = gelu_f32(*x));
}

/// One value; NaN stays NaN, ±∞ give +∞ and 0.
#[inline]
pub fn gelu_f32(x: f32) -> f32 {
    let e = erf(x * std::f32::consts::FRAC_1_SQRT_2);
    // Below −10, 1 + erf underflows to 0 (and −∞·0 would be NaN); the true value is > −1e−20.
    if x < -10.0 { 0.0 } else { 0.5 * x * (1.0 + e) }
}

/// erf by A&S 7.1.26: `1 − t·P(t)·exp(−z²)`, `t = 1/(1 + p·|z|)`, odd in z.
#[inline]
fn erf(z: f32) -> f32 {
    const P: f32 = 0.327_591_1;
    const A: [f32; 5] = [0.254_829_6, -0.284_496_74, 1.421_413_7, -1.453_152_1, 1.061_405_4];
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
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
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
    fn the_flex_path_agrees_with_burns_gelu() {
        let dev = device();
        let x = rand_tensor([3, 5, 7, 11], 4, &dev) * 6.0;
        let got = to_vec(gelu(x.clone()));
        let want = to_vec(activation::gelu(x));
        let worst = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(worst < 2e-6, "max |fast − burn| = {worst}");
    }
}
