//! Where a checkpoint's validation error comes from: the sampling path (prior latents, VAE_norm's
//! normals) against the same path with zero latents, and the reconstruction path (posterior means,
//! true normals), each as the RMS (mm) of the UV image on evenly spaced validation frames, beside the
//! skinned template's (all-zero offsets).
//!
//! `cargo run --release -p drape-stages --example val_probe -- CHECKPOINT TRAINING_SET [FRAMES]`

use std::path::Path;

use drape_model::burn::prelude::*;
use drape_model::loss::masked_l2;
use drape_model::{Conditions, Latents};
use drape_stages::train_run::tensors;
use drape_stages::training_set::{Split, TrainingSet};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (ckpt, data) = (Path::new(&args[1]), Path::new(&args[2]));
    let n: usize = args.get(3).map_or(48, |s| s.parse().unwrap());
    let split = if args.get(4).is_some_and(|s| s == "train") {
        Split::Train
    } else {
        Split::Val
    };
    let dev = Device::flex();
    let (model, config) = drape_model::checkpoint::open_pyramid(ckpt, &dev).unwrap();
    let set = TrainingSet::open(data, split).unwrap();
    let picks: Vec<usize> = (0..n).map(|i| i * set.len() / n).collect();
    let mut sums = [0.0f64; 5];
    for p in picks.chunks(4) {
        let f = set.batch(p);
        let b = tensors(&f, &dev);
        let l2 = |uv: Tensor<4>| masked_l2(uv, b.target.clone(), b.mask.clone()).into_scalar::<f32>() as f64;
        let conds = Conditions::new(&config, b.template.clone(), b.body.clone(), b.mask.clone());
        let sampled = model.sample(&conds, drape_model::SampleOptions::seed(0)).unwrap();
        let lat = model.seeded_latents(f.batch, 0, config.latent_hw(), &dev);
        let zero = Latents {
            levels: lat.levels.iter().map(|z| z.zeros_like()).collect(),
            vae_norm: lat.vae_norm.zeros_like(),
        };
        let zeroed = model.sample_with_latents(&conds, &zero, None).unwrap();
        let (gc, images) = b.prepare(&config);
        let recon = model.reconstruct(&gc, &images, None).unwrap();
        // The sampling path with the true normals.
        let true_n = model
            .sample_with_latents(&conds.clone().with_normals(b.normals.clone()), &lat, None)
            .unwrap();
        let k = p.len() as f64;
        sums[0] += l2(sampled.uv) * k;
        sums[1] += l2(zeroed.uv) * k;
        sums[2] += l2(recon.uv) * k;
        sums[3] += l2(true_n.uv) * k;
        sums[4] += l2(b.target.zeros_like()) * k;
    }
    let names = [
        "sampling (prior z, VAE_norm normals)",
        "sampling, z = 0",
        "reconstruction (posterior means, true normals)",
        "sampling, true normals",
        "template (zero offsets)",
    ];
    for (name, s) in names.iter().zip(sums) {
        println!("{name:50} {:.2} mm RMS", (s / n as f64).sqrt() * 1000.0);
    }
}
