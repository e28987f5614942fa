//! Training on tiny data (the tiny fixture config, 64×32): the loss on a fixed batch falls by half (2.9-3.5×
//! measured over 100 steps; each run's initial weights follow from its seed alone, whatever runs beside it),
//! and a run saved and resumed half way ends at the weights of an uninterrupted run.

use drape_model::burn::prelude::*;
use drape_model::noise::SplitMix64;
use drape_model::train::{BodyContact, TrainBatch, TrainConfig, Trainer};
use drape_model::{Conditions, LevelImages, PyramidConfig, SampleOptions};

fn tiny() -> PyramidConfig {
    let mut c = PyramidConfig::from_json(include_str!("fixtures/tiny.json"), "tiny.json").unwrap();
    c.target = drape_model::config::UvTarget::TemplateOffset;
    c
}

fn rand(shape: [usize; 4], seed: u64, scale: f64, device: &Device) -> Tensor<4> {
    let mut rng = SplitMix64::new(seed);
    let v: Vec<f32> = (0..shape.iter().product())
        .map(|_| ((rng.next_unit() * 2.0 - 1.0) * scale) as f32)
        .collect();
    Tensor::from_data(TensorData::new(v, shape), device)
}

/// A garment-like batch: a rectangle mask on each atlas half, a smooth offset field (a few cm)
/// that depends on the "body" image, so there is something to learn from the conditions.
fn batch(config: &PyramidConfig, b: usize, seed: u64, device: &Device) -> TrainBatch {
    let [h, w] = config.atlas;
    let mut m = vec![0.0f32; b * h * w];
    let mut target = vec![0.0f32; b * 3 * h * w];
    let body = rand([b, 3, h, w], seed, 0.5, device);
    let bv = body.clone().into_data().try_to_vec::<f32>().unwrap();
    for k in 0..b {
        for i in 0..h {
            for j in 0..w {
                let half = i % (h / 2);
                if half >= h / 8 && half < h / 2 - h / 8 && j >= w / 4 && j < w - w / 4 {
                    m[k * h * w + i * w + j] = 1.0;
                    for c in 0..3 {
                        let p = ((k * 3 + c) * h + i) * w + j;
                        target[p] = 0.05 * ((i as f32 / h as f32) * 3.0 + c as f32).sin() + 0.02 * bv[p];
                    }
                }
            }
        }
    }
    let mask = Tensor::from_data(TensorData::new(m, [b, 1, h, w]), device);
    TrainBatch {
        target: Tensor::from_data(TensorData::new(target, [b, 3, h, w]), device),
        template: rand([b, 3, h, w], seed + 1, 0.5, device) * mask.clone(),
        body: body * mask.clone(),
        normals: rand([b, 3, h, w], seed + 2, 1.0, device) * mask.clone(),
        mask,
        contact: None,
        motion: None,
    }
}

fn to_vec(t: Tensor<4>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

/// Outputs that depend on every part's weights: the sampling path (decoders, VAE_norm, condition
/// encoders, upscalers) and the reconstruction path's posterior means (the level encoders).
fn fingerprint(t: &Trainer, b: &TrainBatch) -> Vec<f32> {
    let model = t.model.valid();
    let dev = Device::flex();
    let b = TrainBatch {
        target: b.target.clone().to_device(&dev),
        template: b.template.clone().to_device(&dev),
        body: b.body.clone().to_device(&dev),
        normals: b.normals.clone().to_device(&dev),
        mask: b.mask.clone().to_device(&dev),
        contact: None,
        motion: None,
    };
    let conds = Conditions::new(&t.pyramid, b.template.clone(), b.body.clone(), b.mask.clone());
    let mut v = to_vec(model.sample(&conds, SampleOptions::seed(3)).unwrap().uv);
    let (conds, images): (Conditions, Vec<LevelImages>) = b.prepare(&t.pyramid);
    let r = model.reconstruct(&conds, &images, None).unwrap();
    for l in r.levels {
        v.extend(to_vec(l.posterior.mean));
    }
    v
}

#[test]
fn adam_steps_on_a_fixed_batch_halve_the_loss() {
    let device = Device::flex().autodiff();
    let config = tiny();
    let tc = TrainConfig {
        lr: 2e-3,
        batch: 2,
        ..TrainConfig::default()
    };
    let mut t = Trainer::new(config.clone(), tc, &device);
    let b = batch(&config, 2, 11, &device);
    let first = t.step(&b).unwrap();
    let mut last = first.clone();
    for _ in 0..100 {
        last = t.step(&b).unwrap();
    }
    assert!(first.total.is_finite() && last.total.is_finite());
    assert!(
        last.reconstruction() < first.reconstruction() / 2.0,
        "last level L2 {:.3e} -> {:.3e}",
        first.reconstruction(),
        last.reconstruction()
    );
    // VAE_norm learns too (its own loss).
    assert!(last.normals < first.normals, "{} -> {}", first.normals, last.normals);
    assert_eq!(t.state.step, 101);
}

/// The collision term against the L2 term that pulls the other way: the contact plane is put 3 mm
/// *outside* the target (along +z, the body normal), so fitting the target puts the garment 3 mm
/// inside, 7 mm short of the 4 mm margin. Trained alike from the same weights, the run with the
/// term ends with the sampled garment's collision cost well below the run without it.
#[test]
fn the_collision_term_keeps_the_garment_out_of_the_body() {
    let device = Device::flex().autodiff();
    let config = tiny();
    let mut b = batch(&config, 2, 5, &device);
    let [n, _, h, w] = b.target.dims();
    let garment = b.template.clone() + b.target.clone();
    let plus_z = Tensor::<4>::cat(
        vec![
            Tensor::zeros([n, 2, h, w], &device),
            Tensor::ones([n, 1, h, w], &device),
        ],
        1,
    );
    b.contact = Some(BodyContact {
        point: garment + plus_z.clone().mul_scalar(0.003),
        normal: plus_z,
    });
    let cost = |t: &Trainer| {
        let dev = Device::flex();
        let model = t.model.valid();
        let (tmpl, mask) = (b.template.clone().to_device(&dev), b.mask.clone().to_device(&dev));
        let conds = Conditions::new(&t.pyramid, tmpl.clone(), b.body.clone().to_device(&dev), mask.clone());
        let uv = model.sample(&conds, SampleOptions::seed(1)).unwrap().uv;
        let c = b.contact.clone().unwrap();
        drape_model::loss::collision(
            tmpl + uv,
            c.point.to_device(&dev),
            c.normal.to_device(&dev),
            mask,
            0.004,
        )
        .into_scalar::<f32>()
    };
    let run = |weight: f64| {
        let tc = TrainConfig {
            lr: 2e-3,
            batch: 2,
            collision: weight,
            ..TrainConfig::default()
        };
        let mut t = Trainer::new(config.clone(), tc, &device);
        let mut last = None;
        for _ in 0..80 {
            last = Some(t.step(&b).unwrap());
        }
        (cost(&t), last.unwrap())
    };
    let (without, off) = run(0.0);
    let (with, on) = run(100.0);
    eprintln!("collision cost of the sampled garment: {without:.3e} m² without the term, {with:.3e} with it");
    assert_eq!(off.collision, 0.0, "an off term is not computed");
    assert!(on.collision > 0.0 && on.total.is_finite());
    // Measured over 80 steps: 1.4e-4 to 2.2e-4 m² without the term (the fit pulls the garment
    // inside), 2.8e-5 to 4.5e-5 with it: 3.2 to 7.9× less. The spread is rounding: the same
    // gradients summed in another order (session 23's convolution gradients, equal to burn's to
    // 2e-5) take the unconstrained 80-step trajectory elsewhere. A term that did nothing gives 1×.
    assert!(
        with < without / 2.5,
        "collision cost with the term {with:.3e}, without {without:.3e}"
    );
}

#[test]
fn a_resumed_run_ends_at_the_weights_of_an_uninterrupted_one() {
    let device = Device::flex().autodiff();
    let config = tiny();
    let tc = TrainConfig {
        lr: 1e-3,
        batch: 2,
        // A short window so the β ramp starts inside the run and its state crosses the save.
        plateau_window: 1,
        plateau_tolerance: 10.0,
        beta_ramp_steps: 4,
        ..TrainConfig::default()
    };
    let batches: Vec<TrainBatch> = (0..6).map(|s| batch(&config, 2, 100 + s, &device)).collect();
    let mut a = Trainer::new(config.clone(), tc.clone(), &device);
    // Same initial weights for the second run: save the fresh model and start b from it.
    let dir = tempfile::tempdir().unwrap();
    a.save(&dir.path().join("init")).unwrap();
    for b in &batches {
        a.step(b).unwrap();
    }
    let mut b = Trainer::resume(&dir.path().join("init"), &config, &tc, &device).unwrap();
    for x in &batches[..3] {
        b.step(x).unwrap();
    }
    b.save(&dir.path().join("half")).unwrap();
    // Saving again over an existing checkpoint swaps it whole.
    b.save(&dir.path().join("half")).unwrap();
    drop(b);
    let mut c = Trainer::resume(&dir.path().join("half"), &config, &tc, &device).unwrap();
    assert_eq!(c.state.step, 3);
    for x in &batches[3..] {
        c.step(x).unwrap();
    }
    assert_eq!(c.state, a.state, "schedule and step");
    assert!(a.state.schedule.ramp_from.is_some(), "the ramp started");
    let probe = batch(&config, 1, 999, &device);
    let (fa, fc) = (fingerprint(&a, &probe), fingerprint(&c, &probe));
    assert!(fa.iter().any(|v| *v != 0.0));
    assert_eq!(fa, fc, "resumed weights differ from the uninterrupted run's");
    // And the check can fail: one more step moves the weights.
    c.step(&batches[0]).unwrap();
    assert_ne!(fingerprint(&c, &probe), fa);
    // A resume with other settings is refused, naming them.
    let other = TrainConfig { lr: 5e-4, ..tc };
    let e = Trainer::resume(&dir.path().join("half"), &config, &other, &device)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("same settings"), "{e}");
}

/// The paper's incremental phases: level 0 trained as a pyramid of its own (the config's first
/// level, its upscaler bringing it to the atlas), then extended with fresh finer levels that add
/// nothing until trained; the coarse level keeps its weights, a config that is not a prefix is refused.
#[test]
fn a_coarse_phase_trains_alone_and_extends_to_the_whole_pyramid() {
    let device = Device::flex().autodiff();
    let whole = tiny();
    let mut coarse = whole.clone();
    coarse.levels.truncate(1);
    coarse.validate().unwrap();
    let tc = TrainConfig {
        lr: 2e-3,
        batch: 2,
        ..TrainConfig::default()
    };
    let mut t = Trainer::new(coarse.clone(), tc.clone(), &device);
    let b = batch(&coarse, 2, 21, &device);
    let first = t.step(&b).unwrap();
    let mut last = first.clone();
    for _ in 0..100 {
        last = t.step(&b).unwrap();
    }
    assert_eq!(first.levels.len(), 1, "one level trained");
    // Slower than the whole pyramid's halving (the fixture's row-dependent target is hard to place
    // at 32×16 with no finer level): 11 % measured over 100 steps.
    assert!(
        last.reconstruction() < 0.95 * first.reconstruction(),
        "level 0 alone: {:.3e} -> {:.3e}",
        first.reconstruction(),
        last.reconstruction()
    );
    let trained = t.model.clone();
    let extended =
        drape_model::train::extend_model(trained.clone(), &coarse, &whole, 5, &device).expect("a prefix extends");
    assert_eq!(extended.levels.len(), 2);
    let dev = Device::flex();
    let probe = batch(&whole, 1, 77, &dev);
    let conds = Conditions::new(&whole, probe.template.clone(), probe.body.clone(), probe.mask.clone());
    let opts = SampleOptions::seed(4).stop_after(0);
    let coarse_conds = Conditions::new(&coarse, probe.template.clone(), probe.body.clone(), probe.mask.clone());
    let a = trained.valid().sample(&coarse_conds, opts).unwrap();
    let e = extended.valid().sample(&conds, opts).unwrap();
    let (la, le) = (to_vec(a.levels[0].clone()), to_vec(e.levels[0].clone()));
    assert!(la.iter().any(|v| v.abs() > 1e-4), "level 0 learnt an offset");
    assert_eq!(la, le, "the extension changed the trained level 0");
    // The fresh level 1 adds no residual until trained: its decoder's head is zero.
    let head = extended.levels[1]
        .decoder
        .head
        .weight
        .val()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    assert!(!head.is_empty() && head.iter().all(|v| *v == 0.0));
    // Extended with the push-pull fill in place of the upscalers (`drape train --upscale fill`): the
    // trained level 0 is kept, its upscaler dropped.
    let mut fill = whole.clone();
    fill.levels.iter_mut().for_each(|l| l.upscaler = None);
    let f = drape_model::train::extend_model(trained.clone(), &coarse, &fill, 5, &device)
        .expect("upscalers aside, a prefix");
    assert!(f.levels.iter().all(|l| l.upscaler.is_none()));
    let fl = to_vec(f.valid().sample(&conds, opts).unwrap().levels[0].clone());
    assert_eq!(la, fl, "level 0 itself does not depend on its upscaler");
    // Deepened: two more blocks in each of level 0's decoder stages. The trained blocks keep their
    // place, the fresh ones (layer scale 1e-6) change level 0's output by about that fraction.
    let mut deep = coarse.clone();
    deep.levels[0].decoder.stages.iter_mut().for_each(|s| s.2 += 2);
    let d = drape_model::train::extend_model(trained.clone(), &coarse, &deep, 5, &device).expect("a deeper decoder");
    for (sd, st) in d.levels[0].decoder.stages.iter().zip(&trained.levels[0].decoder.stages) {
        assert_eq!(sd.blocks.blocks.len(), st.blocks.blocks.len() + 2);
        let w = |b: &drape_model::block::ConvNextBlock| to_vec(b.dwconv.weight.val());
        assert_eq!(
            w(&sd.blocks.blocks[0]),
            w(&st.blocks.blocks[0]),
            "the trained blocks come first"
        );
    }
    let ld = to_vec(d.valid().sample(&coarse_conds, opts).unwrap().levels[0].clone());
    let worst = la.iter().zip(&ld).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    let scale = la.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(
        worst > 0.0 && worst < 1e-3 * scale,
        "deepened level 0 moved by {worst} (scale {scale})"
    );
    // The fresh blocks start at the deepened config's layer scale; the trained ones keep theirs.
    let mut loud = deep.clone();
    loud.levels[0].decoder.layer_scale = 0.1;
    let l = drape_model::train::extend_model(trained.clone(), &coarse, &loud, 5, &device).expect("a deeper decoder");
    let gamma = |b: &drape_model::block::ConvNextBlock| b.layer_scale.val().into_data().try_to_vec::<f32>().unwrap();
    let (stage, before) = (
        &l.levels[0].decoder.stages[0].blocks.blocks,
        &trained.levels[0].decoder.stages[0].blocks.blocks,
    );
    assert_eq!(
        gamma(&stage[0]),
        gamma(&before[0]),
        "a trained block keeps its learnt scale"
    );
    let fresh = gamma(stage.last().unwrap());
    assert!(
        fresh.iter().all(|g| (g - 0.1).abs() < 1e-7),
        "a fresh block starts at 0.1: {fresh:?}"
    );
    // Not a prefix: another level 0, or fewer blocks than trained.
    let mut other = coarse.clone();
    other.levels[0].decoder.kernel += 2;
    assert!(drape_model::train::extend_model(trained.clone(), &other, &whole, 5, &device).is_none());
    let mut shallower = coarse.clone();
    shallower.levels[0].decoder.stages[0].2 -= 1;
    assert!(drape_model::train::extend_model(trained, &coarse, &shallower, 5, &device).is_none());
}

#[test]
fn frozen_levels_keep_their_weights_while_the_finer_ones_learn() {
    let device = Device::flex().autodiff();
    let whole = tiny();
    let mut coarse = whole.clone();
    coarse.levels.truncate(1);
    let tc = TrainConfig {
        lr: 2e-3,
        batch: 2,
        ..TrainConfig::default()
    };
    let b = batch(&whole, 2, 31, &device);
    let mut t = Trainer::new(coarse.clone(), tc.clone(), &device);
    for _ in 0..20 {
        t.step(&b).unwrap();
    }
    let extended = drape_model::train::extend_model(t.model.clone(), &coarse, &whole, 5, &device).unwrap();
    let frozen = TrainConfig {
        frozen_levels: 1,
        ..tc.clone()
    };
    let mut f = Trainer::from_model(extended, whole.clone(), frozen);
    let dev = Device::flex();
    let probe = batch(&whole, 1, 78, &dev);
    let conds = Conditions::new(&whole, probe.template.clone(), probe.body.clone(), probe.mask.clone());
    // Level 0's output (condition encoders, VAE_norm's normals and level 0 itself) and the whole
    // pyramid's, before and after the frozen phase.
    let level0 = |t: &Trainer| {
        let s = t
            .model
            .valid()
            .sample(&conds, SampleOptions::seed(4).stop_after(0))
            .unwrap();
        to_vec(s.levels[0].clone())
    };
    let whole_uv = |t: &Trainer| to_vec(t.model.valid().sample(&conds, SampleOptions::seed(4)).unwrap().uv);
    let (l0_before, uv_before) = (level0(&f), whole_uv(&f));
    let first = f.step(&b).unwrap();
    let mut last = first.clone();
    for _ in 0..40 {
        last = f.step(&b).unwrap();
    }
    assert_eq!(level0(&f), l0_before, "a frozen level (or its conditions) moved");
    let moved = whole_uv(&f)
        .iter()
        .zip(&uv_before)
        .filter(|(a, b)| (*a - *b).abs() > 1e-6)
        .count();
    assert!(
        moved > uv_before.len() / 10,
        "level 1 barely changed the output: {moved} values"
    );
    assert!(
        last.reconstruction() < 0.9 * first.reconstruction(),
        "level 1 on the frozen level 0: {:.3e} -> {:.3e}",
        first.reconstruction(),
        last.reconstruction()
    );
    // Nothing left to train is refused.
    let all = TrainConfig { frozen_levels: 2, ..tc };
    let mut n = Trainer::from_model(f.model.clone(), whole, all);
    assert!(n.step(&b).is_err());
}

/// `frozen_conditions`: the condition encoders and VAE_norm keep their weights bit for bit (their
/// codes and VAE_norm's decoded normals are unchanged), while the level learns (the loss falls and the
/// sampled output moves). Without the flag the same steps move the encoders: the check can fail.
/// The frozen parts run on the inference device; the first step's loss equals the tracked path's.
#[test]
fn frozen_conditions_keep_the_encoders_while_the_levels_learn() {
    let device = Device::flex().autodiff();
    let mut config = tiny();
    config.levels.truncate(1);
    let tc = TrainConfig {
        lr: 2e-3,
        batch: 2,
        ..TrainConfig::default()
    };
    let b = batch(&config, 2, 41, &device);
    let dev = Device::flex();
    let probe = batch(&config, 1, 79, &dev);
    // The condition code, VAE_norm's normals from a fixed prior, and the sampled garment.
    let parts = |t: &Trainer| {
        let m = t.model.valid();
        let z_tb = m
            .conditions
            .encode_template_body(probe.template.clone(), probe.body.clone());
        let codes = to_vec(m.conditions.with_normals(z_tb.clone(), probe.normals.clone()));
        let [n, _, h, w] = z_tb.dims();
        let prior = Tensor::<4>::ones([n, t.pyramid.vae_norm_latent_channels(), h, w], &dev);
        let normals = to_vec(m.vae_norm.decode(prior, z_tb, probe.mask.clone()));
        let conds = Conditions::new(
            &t.pyramid,
            probe.template.clone(),
            probe.body.clone(),
            probe.mask.clone(),
        );
        let uv = to_vec(m.sample(&conds, SampleOptions::seed(4)).unwrap().uv);
        (codes, normals, uv)
    };
    let run = |frozen: bool| {
        let mut t = Trainer::new(
            config.clone(),
            TrainConfig {
                frozen_conditions: frozen,
                ..tc.clone()
            },
            &device,
        );
        let before = parts(&t);
        let first = t.step(&b).unwrap();
        let mut last = first.clone();
        for _ in 0..80 {
            last = t.step(&b).unwrap();
        }
        (before, parts(&t), first.reconstruction(), last.reconstruction())
    };
    let ((codes0, normals0, uv0), (codes1, normals1, uv1), first, last) = run(true);
    assert_eq!(codes1, codes0, "a frozen condition encoder moved");
    assert_eq!(normals1, normals0, "a frozen VAE_norm moved");
    let moved = uv1.iter().zip(&uv0).filter(|(a, b)| (*a - *b).abs() > 1e-6).count();
    assert!(
        moved > uv0.len() / 10,
        "the level barely changed the output: {moved} values"
    );
    assert!(
        last < 0.7 * first,
        "the level on frozen conditions: {first:.3e} -> {last:.3e}"
    );
    // The same steps unfrozen move both; their first step, before any update, sees the code the
    // frozen run computes on the inference device (fused kernels) through burn's tracked ops.
    let ((codes0, normals0, _), (codes1, normals1, _), tracked_first, _) = run(false);
    assert_ne!(codes1, codes0);
    assert_ne!(normals1, normals0);
    assert!(
        (first - tracked_first).abs() <= 1e-4 * tracked_first,
        "first step: frozen {first:.6e}, tracked {tracked_first:.6e}"
    );
}

/// Two frames alike in every image but with opposite targets and opposite motion cues: a level that
/// sees only the images can do no better than their mean (zero) on the sampling path, one that reads
/// the cues tells them apart. (One level, a KL weight of 1 so the latent cannot carry the sign.) And the cue embedding added to a trained model starts as
/// nothing: the extended model samples bit for bit what the trained one does.
#[test]
fn motion_cues_start_as_nothing_and_tell_apart_what_the_images_cannot() {
    use drape_model::config::MotionConfig;
    use drape_model::train::extend_model;
    let device = Device::flex().autodiff();
    let mut plain = tiny();
    plain.levels.truncate(1);
    let mut cued = plain.clone();
    cued.motion = Some(MotionConfig {
        cues: 2,
        hidden: 8,
        version: 1,
    });
    // One frame's images twice; the target and the cues flip sign between them.
    let one = batch(&plain, 1, 21, &device);
    let two = |t: &Tensor<4>| Tensor::cat(vec![t.clone(), t.clone()], 0);
    let target = Tensor::cat(vec![one.target.clone(), one.target.clone().neg()], 0);
    let cues = Tensor::<2>::from_data(TensorData::new(vec![1.0f32, 0.0, -1.0, 0.0], [2, 2]), &device);
    let b = TrainBatch {
        target: target.clone(),
        template: two(&one.template),
        body: two(&one.body),
        normals: two(&one.normals),
        mask: two(&one.mask),
        contact: None,
        motion: Some(cues.clone()),
    };
    let tc = TrainConfig {
        lr: 2e-3,
        batch: 2,
        // A KL weight that closes the latent fast: what the decoder learns must come from the
        // conditions, as on the sampling path.
        beta_start: 1.0,
        beta_max: 1.0,
        ..TrainConfig::default()
    };
    let dev = Device::flex();
    let sampled_l2 = |t: &Trainer, with_cues: bool| {
        let model = t.model.valid();
        // The ground-truth normals, as in training: what is measured is the cues, not VAE_norm.
        let mut conds = Conditions::new(
            &t.pyramid,
            b.template.clone().to_device(&dev),
            b.body.clone().to_device(&dev),
            b.mask.clone().to_device(&dev),
        )
        .with_normals(b.normals.clone().to_device(&dev));
        if with_cues {
            conds = conds.with_motion(cues.clone().to_device(&dev));
        }
        let uv = model.sample(&conds, SampleOptions::seed(2)).unwrap().uv;
        let d = (uv - target.clone().to_device(&dev)) * b.mask.clone().to_device(&dev);
        d.powf_scalar(2.0).sum().into_scalar::<f32>() / b.mask.clone().sum().into_scalar::<f32>()
    };
    let mut blind = Trainer::new(plain.clone(), tc.clone(), &device);
    let extended = extend_model(blind.model.clone(), &plain, &cued, 0, &device).expect("a prefix");
    let mut seeing = Trainer::from_model(extended, cued.clone(), tc);
    let (a, b0) = (blind.model.valid(), seeing.model.valid());
    let conds = Conditions::new(
        &plain,
        one.template.clone().to_device(&dev),
        one.body.clone().to_device(&dev),
        one.mask.clone().to_device(&dev),
    );
    let before = to_vec(a.sample(&conds, SampleOptions::seed(4)).unwrap().uv);
    let conds = conds.with_motion(Tensor::from_data(TensorData::new(vec![0.7f32, -2.0], [1, 2]), &dev));
    assert_eq!(before, to_vec(b0.sample(&conds, SampleOptions::seed(4)).unwrap().uv));
    // A cue-reading model refuses frames without cues rather than reading them as zero.
    let no_cues = Conditions::new(
        &cued,
        one.template.clone().to_device(&dev),
        one.body.clone().to_device(&dev),
        one.mask.clone().to_device(&dev),
    );
    assert!(b0.sample(&no_cues, SampleOptions::seed(4)).is_err());

    let blind_batch = TrainBatch {
        motion: None,
        ..b.clone()
    };
    // 250 steps: with the cues the sampled L2 is at 0.51 × the floor (measured; 0.49 × by 400),
    // without them it stays at 1.02 ×.
    for _ in 0..250 {
        blind.step(&blind_batch).unwrap();
        seeing.step(&b).unwrap();
    }
    // The best that ignores the sign: zero offset, an L2 of the target's own mean square.
    let floor = {
        let m = b.mask.clone().to_device(&dev);
        let t = target.clone().to_device(&dev) * m.clone();
        t.powf_scalar(2.0).sum().into_scalar::<f32>() / m.sum().into_scalar::<f32>()
    };
    let (lb, ls) = (sampled_l2(&blind, false), sampled_l2(&seeing, true));
    assert!(
        lb > 0.9 * floor,
        "blind {lb:.3e} against the sign-blind floor {floor:.3e}"
    );
    assert!(
        ls < 0.7 * floor,
        "with cues {ls:.3e} against the sign-blind floor {floor:.3e} (blind {lb:.3e})"
    );
}
