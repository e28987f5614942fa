//! Forward time per frame of the pyramid's sampling path (condition encoders, VAE_norm decoder, every
//! level's decoder and upscaler) at batch 1 and 4, both configs, every backend built, against the same
//! network in PyTorch CPU (benches/torch_forward.py) with the same thread count.
//!
//!     RAYON_NUM_THREADS=2 cargo bench -p drape-model --bench forward -- \
//!         --torch /tmp/torchvenv/bin/python --threads 2
//!
//! Options: `--configs paper,small`, `--batches 1,4`, `--backends flex[,ndarray][,wgpu]` (default:
//! every backend built; ndarray and wgpu need `--features ndarray` / `wgpu`), `--iters N`,
//! `--torch PYTHON` (omit to skip PyTorch), `--threads N` (PyTorch's; set RAYON_NUM_THREADS for burn),
//! `--train-steps N` (time N Adam steps of the reconstruction path of each config at batch 4 on the
//! flex autodiff device, split into forward, backward and optimiser, and the same step in PyTorch,
//! benches/torch_train.py, where `--torch` is given; 0 to skip; default 2, small config only unless
//! `--train-paper`), `--upscale fill` (the push-pull fill in place of every learned upscaler: the upscaler lever; the parts table
//! names it `level i fill`).

use std::collections::BTreeMap;
use std::process::Command;
use std::time::Instant;

use drape_model::burn::optim::{AdamConfig, GradientsParams};
use drape_model::burn::prelude::*;
use drape_model::burn::tensor::Distribution;
use drape_model::loss::{kl_divergence, masked_l2};
use drape_model::upscaler::{push_pull_fill, resize_to};
use drape_model::{BackendKind, Conditions, LevelImages, Pyramid, PyramidConfig, SampleOptions};

struct Opts {
    configs: Vec<String>,
    batches: Vec<usize>,
    backends: Vec<BackendKind>,
    iters: usize,
    torch: Option<String>,
    threads: usize,
    train_steps: usize,
    train_paper: bool,
    /// `--upscale fill`: time the push-pull fill in place of the learned upscalers.
    fill: bool,
}

fn parse() -> Opts {
    let mut o = Opts {
        configs: vec!["paper".into(), "small".into()],
        batches: vec![1, 4],
        backends: BackendKind::built(),
        iters: 2,
        torch: None,
        threads: std::env::var("RAYON_NUM_THREADS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(2),
        train_steps: 2,
        train_paper: false,
        fill: false,
    };
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    while i < args.len() {
        let v = args.get(i + 1).cloned().unwrap_or_default();
        match args[i].as_str() {
            "--configs" => o.configs = v.split(',').map(String::from).collect(),
            "--batches" => o.batches = v.split(',').map(|b| b.parse().expect("batch")).collect(),
            "--backends" => o.backends = v.split(',').map(|b| b.parse().expect("backend")).collect(),
            "--iters" => o.iters = v.parse().expect("iters"),
            "--torch" => o.torch = Some(v),
            "--threads" => o.threads = v.parse().expect("threads"),
            "--train-steps" => o.train_steps = v.parse().expect("train steps"),
            "--upscale" => o.fill = v == "fill",
            "--train-paper" => {
                o.train_paper = true;
                i += 1;
                continue;
            }
            "--bench" => {
                i += 1;
                continue;
            }
            other => panic!("unknown option {other}"),
        }
        i += 2;
    }
    o
}

fn conditions(config: &PyramidConfig, batch: usize, device: &Device) -> Conditions {
    let [h, w] = config.atlas;
    let mut m = vec![0.0f32; h * w];
    for i in 0..h {
        for j in 0..w {
            let half = i % (h / 2);
            if half >= h / 16 && half < h / 2 - h / 16 && j >= w / 8 && j < w - w / 8 {
                m[i * w + j] = 1.0;
            }
        }
    }
    let rep: Vec<f32> = (0..batch).flat_map(|_| m.iter().copied()).collect();
    let mask = Tensor::<4>::from_data(TensorData::new(rep, [batch, 1, h, w]), device);
    let template = Tensor::<4>::random([batch, 3, h, w], Distribution::Normal(0.0, 1.0), device) * mask.clone();
    let body = Tensor::<4>::random([batch, 3, h, w], Distribution::Normal(0.0, 1.0), device) * mask.clone();
    Conditions::new(config, template, body, mask)
}

fn sync(t: &Tensor<4>) {
    let _ = t.clone().slice([0..1, 0..1, 0..1, 0..1]).into_data();
}

/// The sampling path split into its parts, each timed (ms); the sum is the frame's time.
fn timed_sample(model: &Pyramid, conds: &Conditions, seed: u64, parts: &mut BTreeMap<String, f64>) {
    let device = conds.template.device();
    let [b, _, h, w] = conds.template.dims();
    let r = model.conditions.template.reduction();
    let latents = model.seeded_latents(b, seed, [h / r, w / r], &device);
    let mut time = |name: &str, f: &mut dyn FnMut() -> Tensor<4>| {
        let t = Instant::now();
        let y = f();
        sync(&y);
        *parts.entry(name.to_string()).or_default() += t.elapsed().as_secs_f64() * 1000.0;
        y
    };
    let z_tb = time("conditions", &mut || {
        model
            .conditions
            .encode_template_body(conds.template.clone(), conds.body.clone())
    });
    let normals = time("vae_norm", &mut || {
        model
            .vae_norm
            .decode(latents.vae_norm.clone(), z_tb.clone(), conds.mask.clone())
    });
    let z_cond = time("conditions", &mut || {
        model.conditions.with_normals(z_tb.clone(), normals.clone())
    });
    let mut out: Option<Tensor<4>> = None;
    let n = model.levels.len();
    for (i, level) in model.levels.iter().enumerate() {
        let mask = conds.level_masks[i].clone();
        let lo = time(&format!("level {i} decoder"), &mut || {
            level.decode(latents.levels[i].clone(), z_cond.clone(), mask.clone())
        });
        let acc = match out.take() {
            None => lo,
            Some(p) => p + lo,
        };
        let next_mask = if i + 1 < n {
            conds.level_masks[i + 1].clone()
        } else {
            conds.mask.clone()
        };
        out = Some(match &level.upscaler {
            Some(up) => time(&format!("level {i} upscaler"), &mut || {
                let [_, _, nh, nw] = next_mask.dims();
                resize_to(up.fill(acc.clone(), mask.clone()), [nh, nw]) * next_mask.clone()
            }),
            None if acc.dims()[2..] != next_mask.dims()[2..] => time(&format!("level {i} fill"), &mut || {
                let [_, _, nh, nw] = next_mask.dims();
                resize_to(push_pull_fill(acc.clone(), mask.clone()), [nh, nw]) * next_mask.clone()
            }),
            None => acc,
        });
    }
}

/// Runs one of the benches' PyTorch scripts on `config` and returns its last line's JSON.
fn torch_json(
    python: &str,
    script: &str,
    config: &str,
    batch: usize,
    threads: usize,
    extra: &[String],
) -> Option<serde_json::Value> {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let path = match config {
        "paper" | "small" => format!("{root}/samples/models/{config}.json"),
        file => file.to_string(),
    };
    // OpenMP threads that spin-wait crawl on a shared, oversubscribed CPU (measured 75x slower on the
    // small config); passive waiting is what rayon does too.
    let wait = std::env::var("OMP_WAIT_POLICY").unwrap_or_else(|_| "PASSIVE".into());
    let out = Command::new(python)
        .env("OMP_WAIT_POLICY", wait)
        .arg(format!("{}/benches/{script}", env!("CARGO_MANIFEST_DIR")))
        .args([
            "--config",
            &path,
            "--batch",
            &batch.to_string(),
            "--threads",
            &threads.to_string(),
        ])
        .args(extra)
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!("pytorch failed: {}", String::from_utf8_lossy(&out.stderr));
        return None;
    }
    let line = String::from_utf8_lossy(&out.stdout).lines().last()?.to_string();
    serde_json::from_str(&line).ok()
}

/// The value and the named parts of a PyTorch script's JSON line.
fn torch_parts(v: &serde_json::Value, key: &str) -> Option<(f64, BTreeMap<String, f64>)> {
    let parts = v["parts"]
        .as_object()
        .map(|m| m.iter().map(|(k, x)| (k.clone(), x.as_f64().unwrap_or(0.0))).collect())
        .unwrap_or_default();
    Some((v[key].as_f64()?, parts))
}

/// PyTorch's sampling path, ms per frame, and its parts.
fn torch_time(
    python: &str,
    config: &str,
    batch: usize,
    threads: usize,
    iters: usize,
) -> Option<(f64, BTreeMap<String, f64>)> {
    let v = torch_json(
        python,
        "torch_forward.py",
        config,
        batch,
        threads,
        &["--iters".into(), iters.to_string()],
    )?;
    torch_parts(&v, "ms_per_frame")
}

/// PyTorch's training step (benches/torch_train.py), s per step, and its parts (forward, backward,
/// optimiser).
fn torch_train_time(
    python: &str,
    config: &str,
    batch: usize,
    threads: usize,
    steps: usize,
) -> Option<(f64, BTreeMap<String, f64>)> {
    let v = torch_json(
        python,
        "torch_train.py",
        config,
        batch,
        threads,
        &["--steps".into(), steps.to_string()],
    )?;
    torch_parts(&v, "s_per_step")
}

/// Seconds per Adam step (reconstruction path, masked L2 + KL, backward, update) at `batch`, and the
/// step's parts: forward (through the loss), backward, optimiser.
fn train_step_time(config: &PyramidConfig, batch: usize, steps: usize) -> (f64, BTreeMap<String, f64>) {
    let device = Device::flex().autodiff();
    let mut model: Pyramid = config.init(&device);
    let [h, w] = config.atlas;
    let conds = conditions(config, batch, &device);
    let normals = Tensor::<4>::random([batch, 3, h, w], Distribution::Normal(0.0, 1.0), &device) * conds.mask.clone();
    let target = Tensor::<4>::random([batch, 3, h, w], Distribution::Normal(0.0, 0.3), &device) * conds.mask.clone();
    let conds = conds.with_normals(normals.clone());
    let images: Vec<LevelImages> = conds
        .level_masks
        .iter()
        .map(|m| LevelImages::downscaled(&target, &conds.template, &conds.body, &normals, m))
        .collect();
    let mut optim = AdamConfig::new().init();
    let mut parts: BTreeMap<String, f64> = BTreeMap::new();
    let mut step = |model: Pyramid, seed: u64, parts: &mut BTreeMap<String, f64>| {
        let t0 = Instant::now();
        let r = model.reconstruct(&conds, &images, Some(seed)).expect("reconstruct");
        let mut loss = masked_l2(r.uv.clone(), target.clone(), conds.mask.clone());
        for (i, l) in r.levels.iter().enumerate() {
            loss =
                loss + masked_l2(
                    l.prediction.clone(),
                    images[i].target.clone(),
                    conds.level_masks[i].clone(),
                ) + kl_divergence(&l.posterior).mul_scalar(1e-3);
        }
        let _ = loss.clone().into_data(); // the forward pass done
        let t1 = Instant::now();
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        let t2 = Instant::now();
        let model = optim.step(1e-4, model, grads);
        let t3 = Instant::now();
        for (name, d) in [("forward", t1 - t0), ("backward", t2 - t1), ("optimiser", t3 - t2)] {
            *parts.entry(name.to_string()).or_default() += d.as_secs_f64();
        }
        model
    };
    model = step(model, 0, &mut parts); // warm-up
    parts.clear();
    let t = Instant::now();
    for s in 0..steps {
        model = step(model, s as u64 + 1, &mut parts);
    }
    let _ = model;
    let secs = t.elapsed().as_secs_f64() / steps as f64;
    parts.values_mut().for_each(|v| *v /= steps as f64);
    (secs, parts)
}

fn main() {
    // As the `drape` binary runs the model (src/main.rs).
    drape_model::backend::keep_large_buffers();
    let o = parse();
    println!(
        "kernels: {} ({})",
        drape_model::backend::kernel_path().name(),
        match drape_model::backend::kernel_path() {
            drape_model::backend::KernelPath::Burn => "burn's ops only, DRAPE_KERNELS=burn",
            drape_model::backend::KernelPath::Portable => "scalar GELU and tanh; convolutions and blocks burn's",
            drape_model::backend::KernelPath::Avx2 => "AVX2 direct convolution, fused block, GELU and tanh",
            drape_model::backend::KernelPath::Avx512 => "AVX-512 convolution, fused block, GELU and tanh",
        }
    );
    println!(
        "pyramid sampling path, forward ms per frame (rayon threads {}, torch threads {}, {} timed runs after a warm-up)",
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "default".into()),
        o.threads,
        o.iters
    );
    println!(
        "{:<7} {:>5} {:<8} {:>12} {:>12} {:>8}",
        "config", "batch", "backend", "burn ms", "torch ms", "ratio"
    );
    let mut details = Vec::new();
    for name in &o.configs {
        let config = PyramidConfig::named_or_file(name).expect("config");
        for &batch in &o.batches {
            let torch = o
                .torch
                .as_deref()
                .and_then(|py| torch_time(py, name, batch, o.threads, o.iters));
            for &kind in &o.backends {
                let device = match kind.device() {
                    Ok(d) => d,
                    Err(e) => {
                        eprintln!("{kind}: {e}");
                        continue;
                    }
                };
                let mut model = config.init(&device);
                if o.fill {
                    model.use_fill_upscaling();
                }
                let conds = conditions(&config, batch, &device);
                // Warm-up (and check that the public path runs).
                let _ = model.sample(&conds, SampleOptions::seed(0)).expect("sample");
                let mut parts = BTreeMap::new();
                let t = Instant::now();
                for it in 0..o.iters {
                    timed_sample(&model, &conds, it as u64, &mut parts);
                }
                let ms = t.elapsed().as_secs_f64() * 1000.0 / o.iters as f64 / batch as f64;
                let (tms, ratio) = match &torch {
                    Some((t, _)) => (format!("{t:.1}"), format!("{:.2}", ms / t)),
                    None => ("-".into(), "-".into()),
                };
                println!(
                    "{:<7} {:>5} {:<8} {:>12.1} {:>12} {:>8}",
                    config.name,
                    batch,
                    kind.name(),
                    ms,
                    tms,
                    ratio
                );
                let per: BTreeMap<String, f64> = parts
                    .into_iter()
                    .map(|(k, v)| (k, v / o.iters as f64 / batch as f64))
                    .collect();
                details.push((
                    config.name.clone(),
                    batch,
                    kind,
                    per,
                    torch.as_ref().map(|t| t.1.clone()),
                ));
            }
        }
    }
    if o.train_steps > 0 {
        println!(
            "\ntraining step (reconstruction path + masked L2 + KL, backward, Adam) on flex autodiff, batch 4, s/step (burn | torch):"
        );
        for name in &o.configs {
            if name == "paper" && !o.train_paper {
                continue;
            }
            let config = PyramidConfig::named_or_file(name).expect("config");
            let (secs, parts) = train_step_time(&config, 4, o.train_steps);
            let torch = o
                .torch
                .as_ref()
                .and_then(|py| torch_train_time(py, name, 4, o.threads, o.train_steps));
            let frames_per_hour = 4.0 * 3600.0 / secs;
            let vs = match &torch {
                Some((t, _)) => format!(" | torch {t:.2} s/step, ratio {:.2}", secs / t),
                None => String::new(),
            };
            println!(
                "{:<7} {secs:.2} s/step ({:.1} frames/s, {frames_per_hour:.0} frames per hour){vs}",
                config.name,
                4.0 / secs,
            );
            for (part, s) in &parts {
                let t = torch
                    .as_ref()
                    .and_then(|(_, tp)| tp.get(part))
                    .map(|t| format!(" | {t:.3}"))
                    .unwrap_or_default();
                println!("  {part:<10} {s:.3}{t}");
            }
        }
    }
    println!("\nper part, ms per frame (burn | torch):");
    for (name, batch, kind, per, torch) in details {
        let parts: Vec<String> = per
            .iter()
            .map(|(k, v)| {
                let t = torch
                    .as_ref()
                    .and_then(|t| t.get(k))
                    .map(|t| format!(" | {t:.1}"))
                    .unwrap_or_default();
                format!("{k} {v:.1}{t}")
            })
            .collect();
        println!("{name} b{batch} {kind}: {}", parts.join("; "));
    }
}
