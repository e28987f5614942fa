//! Can the first `L` levels fit a fixed batch of real training frames? A diagnostic for a run whose
//! loss stays flat: if a fixed batch cannot be fitted either, the trouble is the model or its
//! optimisation, not the data's variety. Prints the level's masked L2 beside the template's (zero
//! offsets) every 25 steps.
//!
//! `cargo build --release -p drape-model -p drape-stages -p drape --examples`, then
//! `target/release/examples/overfit TRAINING_SET FRAMES STEPS [LEVELS]` (env: `LR`, default 1e-3; `BETA`, default 1e-2; `EPS`, Adam's ε, default 1e-8; `LAYER_SCALE` of the levels' blocks, default the config's; `LAST_CHANNELS` of level 0's
//! last transposed conv (the head maps them to 3);
//! `INIT=default` keeps the default-initialised heads rather than zero ones).

use std::path::Path;

use drape_model::PyramidConfig;
use drape_model::burn::prelude::*;
use drape_model::loss::masked_l2;
use drape_model::train::{TrainConfig, Trainer};
use drape_stages::train_run::tensors;
use drape_stages::training_set::{Split, TrainingSet};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let data = Path::new(&args[1]);
    let n: usize = args[2].parse().unwrap();
    let steps: usize = args[3].parse().unwrap();
    let levels: usize = args.get(4).map_or(1, |s| s.parse().unwrap());
    let lr: f64 = std::env::var("LR").map_or(1e-3, |s| s.parse().unwrap());
    let beta: f64 = std::env::var("BETA").map_or(1e-2, |s| s.parse().unwrap());
    let set = TrainingSet::open(data, Split::Train).unwrap();
    let mut config = PyramidConfig::small();
    config.levels.truncate(levels);
    config.target = set.index.target;
    if let Ok(c) = std::env::var("LAST_CHANNELS") {
        // Level 0's last transposed conv to C channels and a C → 3 head (the config's: 3 → 3).
        let c: usize = c.parse().unwrap();
        let d = &mut config.levels[0].decoder;
        let last = d.stages.len() - 1;
        d.stages[last].1 = Some(c);
    }
    if let Ok(ls) = std::env::var("LAYER_SCALE") {
        let ls: f64 = ls.parse().unwrap();
        for l in &mut config.levels {
            l.decoder.layer_scale = ls;
            l.encoder.trunk.layer_scale = ls;
        }
    }
    let dev = Device::flex().autodiff();
    let picks: Vec<usize> = (0..n).map(|i| i * set.len() / n).collect();
    let f = set.batch(&picks);
    let mut b = tensors(&f, &dev);
    // BODY_REL=1: the body image relative to the template (posed body − rest garment), a test of
    // whether the pose signal is buried under the body's absolute coordinates.
    if std::env::var("BODY_REL").is_ok() {
        b.body = (b.body - b.template.clone()) * b.mask.clone();
    }
    let template_l2 = masked_l2(b.target.zeros_like(), b.target.clone(), b.mask.clone()).into_scalar::<f32>();
    let tc = TrainConfig {
        lr,
        batch: n,
        beta_start: beta,
        beta_max: beta,
        adam_epsilon: std::env::var("EPS").map_or(1e-8, |s| s.parse().unwrap()),
        ..TrainConfig::default()
    };
    let mut trainer = if std::env::var("INIT").is_ok_and(|s| s == "default") {
        dev.seed(0);
        Trainer::from_model(config.init(&dev), config.clone(), tc)
    } else {
        Trainer::new(config.clone(), tc, &dev)
    };
    println!("{n} frames, {levels} level(s), lr {lr}: template L2 {template_l2:.3e}");
    let started = std::time::Instant::now();
    for s in 0..steps {
        let l = trainer.step(&b).unwrap();
        if s % 25 == 0 || s + 1 == steps {
            println!(
                "step {s:4}: level L2 {:.3e} ({:.2} of the template's), kl {:.3}, normals {:.3}, {:.1} s",
                l.reconstruction(),
                l.reconstruction() / template_l2 as f64,
                l.kl.last().copied().unwrap_or(0.0),
                l.normals,
                started.elapsed().as_secs_f64()
            );
        }
    }
}
