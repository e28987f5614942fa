//! Seeded latent noise, drawn on the host (SplitMix64 + Box–Muller) so that the same seed gives the
//! same latents, and so the same output, on every backend.

use burn::prelude::*;

/// A small, fast, reproducible generator (SplitMix64).
#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1].
    pub fn next_unit(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 / (1u64 << 53) as f64
    }

    /// `n` standard normal samples.
    pub fn normals(&mut self, n: usize) -> Vec<f32> {
        let mut out = Vec::with_capacity(n + 1);
        while out.len() < n {
            let u1 = self.next_unit();
            let u2 = self.next_unit();
            let r = (-2.0 * u1.ln()).sqrt();
            let t = std::f64::consts::TAU * u2;
            out.push((r * t.cos()) as f32);
            out.push((r * t.sin()) as f32);
        }
        out.truncate(n);
        out
    }
}

/// A `[B, C, h, w]` standard normal tensor from a seed and a stream id (level index, VAE_norm, ...):
/// independent streams for independent latents, each reproducible on its own.
pub fn gaussian(shape: [usize; 4], seed: u64, stream: u64, device: &Device) -> Tensor<4> {
    let mut rng = SplitMix64::new(seed ^ stream.wrapping_mul(0xD6E8_FEB8_6659_FD93));
    let values = rng.normals(shape.iter().product());
    Tensor::from_data(TensorData::new(values, shape), device)
}

/// The stream id of VAE_norm's latent; levels use their index.
pub const VAE_NORM_STREAM: u64 = 1000;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_have_unit_moments_and_repeat_per_seed() {
        let a = SplitMix64::new(42).normals(100_000);
        let b = SplitMix64::new(42).normals(100_000);
        assert_eq!(a, b);
        let mean = a.iter().map(|&x| x as f64).sum::<f64>() / a.len() as f64;
        let var = a.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / a.len() as f64;
        assert!(mean.abs() < 0.02, "{mean}");
        assert!((var - 1.0).abs() < 0.02, "{var}");
        let c = SplitMix64::new(43).normals(10);
        assert_ne!(&a[..10], &c[..]);
    }
}
