//! Helpers shared by the unit tests.

use burn::prelude::*;

use crate::noise::SplitMix64;

pub(crate) fn device() -> Device {
    Device::flex()
}

/// Uniform in [-1, 1), reproducible per seed.
pub(crate) fn rand_tensor<const D: usize>(shape: [usize; D], seed: u64, device: &Device) -> Tensor<D> {
    let mut rng = SplitMix64::new(seed);
    let n = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|_| (rng.next_unit() * 2.0 - 1.0) as f32).collect();
    Tensor::from_data(TensorData::new(v, shape), device)
}

pub(crate) fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().expect("f32 data")
}
