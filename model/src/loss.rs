//! Losses of the UV-image cVAE: masked L2 on the UV image and the KL term (DESIGN.md §2). The 3D
//! terms (L2 3D, body collision, edge and normal losses) need the mesh and live with training.

use burn::prelude::*;

use crate::encoder::Posterior;

/// Mean squared error over the pixels inside `mask`: `Σ mask·(pred − target)² / (3·Σ mask)`.
/// `pred`, `target`: `[B, 3, h, w]`; `mask`: `[B, 1, h, w]`.
pub fn masked_l2(pred: Tensor<4>, target: Tensor<4>, mask: Tensor<4>) -> Tensor<1> {
    let [_, c, _, _] = pred.dims();
    let diff = (pred - target) * mask.clone(); // [B, 3, h, w]
    let num = diff.powi_scalar(2).sum(); // [1]
    let den = mask.sum().mul_scalar(c as f32).clamp_min(1.0); // [1]
    num / den
}

/// KL(q ‖ N(0, I)) summed over the latent, averaged over the batch.
pub fn kl_divergence(posterior: &Posterior) -> Tensor<1> {
    let [b, _, _, _] = posterior.mean.dims();
    let m = posterior.mean.clone();
    let lv = posterior.log_var.clone();
    let term = lv.clone().exp() + m.powi_scalar(2) - lv - 1.0; // [B, C, 8, 4]
    term.sum().mul_scalar(0.5 / b as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::device;

    #[test]
    fn masked_l2_ignores_background() {
        let dev = device();
        let pred = Tensor::<4>::zeros([1, 3, 2, 2], &dev);
        let target = Tensor::<4>::from_data(
            TensorData::new(
                vec![
                    1.0f32, 100.0, 1.0, 100.0, 1.0, 100.0, 1.0, 100.0, 1.0, 100.0, 1.0, 100.0,
                ],
                [1, 3, 2, 2],
            ),
            &dev,
        );
        let mask = Tensor::<4>::from_data(TensorData::new(vec![1.0f32, 0.0, 1.0, 0.0], [1, 1, 2, 2]), &dev);
        let l = masked_l2(pred, target, mask).into_scalar::<f32>();
        assert!((l - 1.0).abs() < 1e-6, "{l}");
    }

    #[test]
    fn kl_is_zero_for_the_prior_and_analytic_otherwise() {
        let dev = device();
        let p = Posterior {
            mean: Tensor::zeros([2, 1, 8, 4], &dev),
            log_var: Tensor::zeros([2, 1, 8, 4], &dev),
        };
        assert!(kl_divergence(&p).into_scalar::<f32>().abs() < 1e-7);
        // mean 1, var e: per element 0.5 (e + 1 - 1 - 1) = 0.5 (e - 1); 32 elements per sample.
        let p = Posterior {
            mean: Tensor::ones([2, 1, 8, 4], &dev),
            log_var: Tensor::ones([2, 1, 8, 4], &dev),
        };
        let want = 32.0 * 0.5 * (std::f32::consts::E - 1.0);
        let got = kl_divergence(&p).into_scalar::<f32>();
        assert!((got - want).abs() < 1e-4, "{got} vs {want}");
    }
}
