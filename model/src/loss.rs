//! Losses of the UV-image cVAE: masked L2 on the UV image, the KL term and the body collision term
//! (DESIGN.md §2). The other 3D terms (L2 3D, edge and normal losses) need the mesh.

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

/// Each pixel's gap `(x − b)·n` from its body contact plane `[B, 1, h, w]` (m), and 1 where a
/// body was within reach (a non-zero normal), else 0 `[B, 1, h, w]`. Inputs as [`collision`]'s.
pub fn contact_gap(garment: Tensor<4>, point: Tensor<4>, normal: Tensor<4>) -> (Tensor<4>, Tensor<4>) {
    let reach = normal.clone().powi_scalar(2).sum_dim(1).greater_elem(1e-4).float();
    ((((garment - point) * normal).sum_dim(1)), reach)
}

/// The paper's body collision term: per garment pixel, the gap `d = (x − b)·n` of the canonical
/// garment point `x` from the pixel's body contact plane (point `b`, normal `n`: the posed body's
/// tangent plane nearest the simulated garment, brought into the pixel's canonical frame so that
/// `d` is the *posed* gap, `GarmentFrame::unpose_planes`), and the mean over the pixels inside
/// `mask` of `relu(ε − d)²` (m², the unit of the L2 terms beside it; squared so that its gradient,
/// like theirs, shrinks with the violation). A pixel whose normal is zero has no body within
/// reach and costs nothing. `garment`, `point`: `[B, 3, h, w]` m; `normal` `[B, 3, h, w]`
/// (about unit length); `mask` `[B, 1, h, w]`; `eps` m.
///
/// Why not the rest body under the same pixel: unposed, the simulated cloth lies inside the rest
/// body at 13-26 % of its pixels (by 30-45 mm at the 1st percentile: the folds behind bent knees
/// and hips map inside), where posed it is inside at 0.1 %; that check would fight the ground truth.
pub fn collision(garment: Tensor<4>, point: Tensor<4>, normal: Tensor<4>, mask: Tensor<4>, eps: f32) -> Tensor<1> {
    let (gap, reach) = contact_gap(garment, point, normal);
    let violation = gap.neg().add_scalar(eps).clamp_min(0.0) * mask.clone() * reach; // [B, 1, h, w] m
    let num = violation.powi_scalar(2).sum(); // [1]
    num / mask.sum().clamp_min(1.0)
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

    /// Four pixels on a body at z = 0 with normal +z, ε = 4 mm: a garment 10 mm outside costs
    /// nothing, 1 mm outside (3 mm short of ε) 9e-6 m², 2 mm inside (6 mm short) 36e-6 m²; the
    /// fourth pixel is inside too but outside the mask. Mean over the 3 masked pixels. Then the
    /// same with the second pixel out of the body's reach (zero normal): it costs nothing.
    #[test]
    fn collision_penalises_only_the_masked_pixels_within_the_margin() {
        let dev = device();
        let img = |v: Vec<f32>, c: usize| Tensor::<4>::from_data(TensorData::new(v, [1, c, 2, 2]), &dev);
        let z = [0.010f32, 0.001, -0.002, -0.050];
        let mut garment = vec![0.3f32; 8]; // x and y are anything: only the normal direction counts
        garment.extend(z);
        let body = img(vec![0.0; 12], 3);
        let normals = img([vec![0.0f32; 8], vec![1.0; 4]].concat(), 3);
        let mask = img(vec![1.0, 1.0, 1.0, 0.0], 1);
        let got = collision(img(garment.clone(), 3), body.clone(), normals, mask.clone(), 0.004).into_scalar::<f32>();
        let want = (0.0 + 9e-6 + 36e-6) / 3.0;
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
        let unreached = img([vec![0.0f32; 8], vec![1.0, 0.0, 1.0, 1.0]].concat(), 3);
        let got = collision(img(garment, 3), body, unreached, mask, 0.004).into_scalar::<f32>();
        let want = 36e-6 / 3.0;
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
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
