//! The pyramid on the small config with synthetic tensors: shapes at every level, masking, seeds,
//! early stop, the reconstruction path, optimiser steps, checkpoints and backend agreement.

use drape_model::burn::module::Module;
use drape_model::burn::optim::{AdamConfig, GradientsParams};
use drape_model::burn::prelude::*;
use drape_model::checkpoint::{load_part, load_pyramid, open_pyramid, save_part, save_pyramid};
use drape_model::loss::{kl_divergence, masked_l2};
use drape_model::noise::SplitMix64;
use drape_model::{BackendKind, Conditions, LevelImages, ModelError, Pyramid, PyramidConfig, SampleOptions};

fn rand(shape: [usize; 4], seed: u64, device: &Device) -> Tensor<4> {
    let mut rng = SplitMix64::new(seed);
    let v: Vec<f32> = (0..shape.iter().product())
        .map(|_| (rng.next_unit() * 2.0 - 1.0) as f32)
        .collect();
    Tensor::from_data(TensorData::new(v, shape), device)
}

fn to_vec(t: Tensor<4>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

/// A mask with a rectangle on each half of the atlas (whole cells at every level's resolution).
fn mask(config: &PyramidConfig, batch: usize, device: &Device) -> Tensor<4> {
    let [h, w] = config.atlas;
    let mut m = vec![0.0f32; batch * h * w];
    for b in 0..batch {
        for i in 0..h {
            for j in 0..w {
                let half = i % (h / 2);
                if half >= h / 8 && half < h / 2 - h / 8 && j >= w / 4 && j < w - w / 4 + 8 * b {
                    m[b * h * w + i * w + j] = 1.0;
                }
            }
        }
    }
    Tensor::from_data(TensorData::new(m, [batch, 1, h, w]), device)
}

fn conditions(config: &PyramidConfig, batch: usize, device: &Device) -> Conditions {
    let [h, w] = config.atlas;
    let m = mask(config, batch, device);
    let template = rand([batch, 3, h, w], 1, device) * m.clone();
    let body = rand([batch, 3, h, w], 2, device) * m.clone();
    Conditions::new(config, template, body, m)
}

fn level_images(
    config: &PyramidConfig,
    conds: &Conditions,
    target: &Tensor<4>,
    normals: &Tensor<4>,
) -> Vec<LevelImages> {
    (0..config.levels.len())
        .map(|i| LevelImages::downscaled(target, &conds.template, &conds.body, normals, &conds.level_masks[i]))
        .collect()
}

fn max_abs_outside(x: &Tensor<4>, mask: &Tensor<4>) -> f32 {
    let outside = mask.ones_like() - mask.clone();
    (x.clone() * outside).abs().max().into_scalar::<f32>()
}

#[test]
fn sampling_shapes_and_masks_at_every_level() {
    let device = Device::flex();
    let config = PyramidConfig::small();
    let model = config.init(&device);
    let conds = conditions(&config, 2, &device);
    let out = model.sample(&conds, SampleOptions::seed(3)).unwrap();
    assert_eq!(out.levels.len(), config.levels.len());
    for (i, (level, lc)) in out.levels.iter().zip(&config.levels).enumerate() {
        let [h, w] = lc.resolution;
        assert_eq!(level.dims(), [2, 3, h, w], "level {i}");
        assert_eq!(
            max_abs_outside(level, &conds.level_masks[i]),
            0.0,
            "level {i} leaks outside its mask"
        );
        let inside = (level.clone() * conds.level_masks[i].clone())
            .abs()
            .sum()
            .into_scalar::<f32>();
        assert!(inside > 0.0, "level {i} is all zero inside the mask");
    }
    let [h, w] = config.atlas;
    assert_eq!(out.uv.dims(), [2, 3, h, w]);
    assert_eq!(out.normals.dims(), [2, 3, h, w]);
    assert_eq!(max_abs_outside(&out.uv, &conds.mask), 0.0);
    assert_eq!(max_abs_outside(&out.normals, &conds.mask), 0.0);
}

#[test]
fn seeds_repeat_and_early_stop_is_a_prefix() {
    let device = Device::flex();
    let config = PyramidConfig::small();
    let model = config.init(&device);
    let conds = conditions(&config, 1, &device);
    let a = model.sample(&conds, SampleOptions::seed(11)).unwrap();
    let b = model.sample(&conds, SampleOptions::seed(11)).unwrap();
    let c = model.sample(&conds, SampleOptions::seed(12)).unwrap();
    assert_eq!(to_vec(a.uv.clone()), to_vec(b.uv.clone()));
    assert_ne!(to_vec(a.uv.clone()), to_vec(c.uv.clone()));
    let early = model.sample(&conds, SampleOptions::seed(11).stop_after(1)).unwrap();
    assert_eq!(early.levels.len(), 2);
    for i in 0..2 {
        assert_eq!(
            to_vec(early.levels[i].clone()),
            to_vec(a.levels[i].clone()),
            "level {i}"
        );
    }
    // Stopping early still gives an atlas-sized, masked image.
    assert_eq!(early.uv.dims(), a.uv.dims());
    assert_eq!(max_abs_outside(&early.uv, &conds.mask), 0.0);
}

#[test]
fn given_normals_bypass_vae_norm() {
    let device = Device::flex();
    let config = PyramidConfig::small();
    let model = config.init(&device);
    let [h, w] = config.atlas;
    let normals = rand([1, 3, h, w], 9, &device);
    let conds = conditions(&config, 1, &device).with_normals(normals.clone());
    let out = model.sample(&conds, SampleOptions::seed(1)).unwrap();
    assert_eq!(to_vec(out.normals), to_vec(normals));
}

#[test]
fn reconstruction_path_shapes_masks_and_determinism() {
    let device = Device::flex();
    let config = PyramidConfig::small();
    let model = config.init(&device);
    let [h, w] = config.atlas;
    let conds = conditions(&config, 2, &device);
    let normals = rand([2, 3, h, w], 5, &device) * conds.mask.clone();
    let conds = conds.with_normals(normals.clone());
    let target = rand([2, 3, h, w], 6, &device) * conds.mask.clone();
    let images = level_images(&config, &conds, &target, &normals);
    let r = model.reconstruct(&conds, &images, None).unwrap();
    assert_eq!(r.levels.len(), config.levels.len());
    for (i, l) in r.levels.iter().enumerate() {
        let [lh, lw] = config.levels[i].resolution;
        assert_eq!(l.prediction.dims(), [2, 3, lh, lw]);
        assert_eq!(
            l.posterior.mean.dims(),
            [2, config.latent[0], config.latent[1], config.latent[2]]
        );
        assert_eq!(max_abs_outside(&l.prediction, &conds.level_masks[i]), 0.0);
    }
    assert_eq!(max_abs_outside(&r.uv, &conds.mask), 0.0);
    let again = model.reconstruct(&conds, &images, None).unwrap();
    assert_eq!(to_vec(r.uv.clone()), to_vec(again.uv));
    let noisy = model.reconstruct(&conds, &images, Some(4)).unwrap();
    assert_ne!(to_vec(r.uv), to_vec(noisy.uv));
    // Missing normals are a clear error.
    let bare = conditions(&config, 2, &device);
    let err = model.reconstruct(&bare, &images, None).unwrap_err();
    assert!(err.to_string().contains("normals"), "{err}");
}

#[test]
fn wrong_input_shapes_are_named() {
    let device = Device::flex();
    let config = PyramidConfig::small();
    let model = config.init(&device);
    let mut conds = conditions(&config, 1, &device);
    conds.body = Tensor::zeros([1, 3, 8, 8], &device);
    let err = model.sample(&conds, SampleOptions::seed(0)).unwrap_err();
    assert!(
        matches!(err, ModelError::Input { ref name, .. } if name == "body"),
        "{err}"
    );
}

/// A few Adam steps on one fixed batch lower the masked L2 + KL loss of the reconstruction path.
#[test]
fn optimiser_steps_lower_the_loss() {
    let device = Device::flex().autodiff();
    let config = PyramidConfig::small();
    let mut model: Pyramid = config.init(&device);
    let [h, w] = config.atlas;
    let conds = conditions(&config, 1, &device);
    let normals = rand([1, 3, h, w], 5, &device) * conds.mask.clone();
    let conds = conds.with_normals(normals.clone());
    let target = rand([1, 3, h, w], 6, &device).mul_scalar(0.5) * conds.mask.clone();
    let images = level_images(&config, &conds, &target, &normals);
    let mut optim = AdamConfig::new().init();
    let loss_of = |model: &Pyramid| {
        let r = model.reconstruct(&conds, &images, Some(1)).unwrap();
        let mut loss = masked_l2(r.uv.clone(), target.clone(), conds.mask.clone());
        for (i, l) in r.levels.iter().enumerate() {
            loss =
                loss + masked_l2(
                    l.prediction.clone(),
                    images[i].target.clone(),
                    conds.level_masks[i].clone(),
                ) + kl_divergence(&l.posterior).mul_scalar(1e-4);
        }
        loss
    };
    let mut losses = Vec::new();
    for _ in 0..6 {
        let loss = loss_of(&model);
        losses.push(loss.clone().into_scalar::<f32>());
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(1e-3, model, grads);
    }
    let end = loss_of(&model).into_scalar::<f32>();
    assert!(losses.iter().all(|l| l.is_finite()));
    assert!(end < 0.8 * losses[0], "loss went {losses:?} -> {end}");
}

#[test]
fn checkpoint_round_trip_and_config_check() {
    let device = Device::flex();
    let config = PyramidConfig::small();
    let model = config.init(&device);
    let dir = tempfile::tempdir().unwrap();
    save_pyramid(&model, &config, dir.path()).unwrap();
    for part in [
        "config.json",
        "levels.0.bpk",
        "levels.0.json",
        "conditions.normals.bpk",
        "vae_norm.json",
    ] {
        assert!(dir.path().join(part).exists(), "{part}");
    }
    let loaded = load_pyramid(dir.path(), &config, &device).unwrap();
    let conds = conditions(&config, 1, &device);
    let a = model.sample(&conds, SampleOptions::seed(2)).unwrap();
    let b = loaded.sample(&conds, SampleOptions::seed(2)).unwrap();
    assert_eq!(to_vec(a.uv), to_vec(b.uv));
    let (_, stored) = open_pyramid(dir.path(), &device).unwrap();
    assert_eq!(stored, config);

    // A config that differs in one field: the error names it.
    let mut other = config.clone();
    other.levels[1].decoder.kernel = 3;
    let err = load_pyramid(dir.path(), &other, &device).unwrap_err();
    match err {
        ModelError::ConfigMismatch {
            field, found, expected, ..
        } => {
            assert_eq!(field, "levels[1].decoder.kernel");
            assert_eq!((found.as_str(), expected.as_str()), ("5", "3"));
        }
        e => panic!("expected a config mismatch, got {e}"),
    }

    // A single part, checked against its own config.
    let base = dir.path().join("upscaler0");
    let up_cfg = config.levels[0].upscaler.clone().unwrap();
    save_part(model.levels[0].upscaler.as_ref().unwrap(), &up_cfg, &base).unwrap();
    let up = load_part(&base, &up_cfg, |c| c.init(&device)).unwrap();
    assert_eq!(up.num_params(), model.levels[0].upscaler.as_ref().unwrap().num_params());
    let mut bad = up_cfg.clone();
    bad.channels[0] += 1;
    assert!(matches!(
        load_part(&base, &bad, |c| c.init(&device)),
        Err(ModelError::ConfigMismatch { .. })
    ));
}

/// The whole sampling path of the inference device agrees with burn's own ops: the flex device without
/// autodiff runs the model's kernels (its GELU and tanh everywhere, the fused ConvNeXt block and dense
/// conv on AVX-512), the autodiff device burn's ops for every layer, so the second is an independent
/// implementation of the same pyramid; burn-ndarray joins when the `ndarray` feature is built (wgpu:
/// tests/wgpu.rs, on smaller tensors). The learned upscalers are swapped for the push-pull fill on
/// both sides: on an autodiff device burn's BatchNorm normalises by the batch (training mode), so
/// they differ by design; their dense conv is checked against burn's in kernels/dense_conv.
#[test]
fn inference_kernels_agree_with_burns_ops() {
    // Fresh blocks start at layer scale 1e-6, where a wrong GELU would not show: make them count.
    let json = PyramidConfig::small()
        .to_json()
        .replace("\"layer_scale\": 1e-6", "\"layer_scale\": 0.5");
    assert!(
        json.contains("\"layer_scale\": 0.5"),
        "the small config's layer scales were not raised"
    );
    let config = PyramidConfig::from_json(&json, "small, layer scale 0.5").unwrap();
    let flex = BackendKind::Flex.device().unwrap();
    let mut model = config.init(&flex);
    let dir = tempfile::tempdir().unwrap();
    save_pyramid(&model, &config, dir.path()).unwrap();
    model.use_fill_upscaling();
    let reference = to_vec(
        model
            .sample(&conditions(&config, 1, &flex), SampleOptions::seed(5))
            .unwrap()
            .uv,
    );
    let scale = reference.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-6);
    let mut others = vec![("flex autodiff (burn's ops)", flex.clone().autodiff())];
    if cfg!(feature = "ndarray") {
        others.push(("ndarray", BackendKind::NdArray.device().unwrap()));
    }
    for (name, device) in others {
        let mut other = load_pyramid(dir.path(), &config, &device).unwrap();
        other.use_fill_upscaling();
        let got = to_vec(
            other
                .sample(&conditions(&config, 1, &device), SampleOptions::seed(5))
                .unwrap()
                .uv,
        );
        assert_eq!(got.len(), reference.len());
        let worst = reference
            .iter()
            .zip(&got)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst / scale < 1e-4, "{name}: max difference {worst} (scale {scale})");
    }
}
