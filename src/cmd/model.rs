//! `drape model`: inspect network configs and checkpoints, import the authors' PyTorch weights, and
//! sample a pyramid on synthetic conditions (a smoke run of inference with timings).

use std::path::PathBuf;
use std::time::Instant;

use drape_stages::model::burn::prelude::*;
use drape_stages::model::{BackendKind, Conditions, ModelInfo, PyramidConfig, SampleOptions, checkpoint, torch_import};

use super::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    command: ModelCommand,
}

#[derive(clap::Subcommand, Debug)]
enum ModelCommand {
    /// Print the parameter count of every part of a config and the totals.
    Info {
        /// `paper`, `small` or a path to a config JSON file.
        #[arg(long, default_value = "paper")]
        config: String,
    },
    /// Convert the authors' PyTorch checkpoint (.pt/.pth) into a drape checkpoint directory.
    Import {
        /// The pyramid checkpoint (dict with key `model`).
        #[arg(long)]
        torch: PathBuf,
        /// The authors' VAE_norm (CVAENorm) checkpoint, if any.
        #[arg(long)]
        torch_vae_norm: Option<PathBuf>,
        /// The config the weights were trained with (`paper`, `small` or a file).
        #[arg(long, default_value = "paper")]
        config: String,
        /// Output checkpoint directory.
        #[arg(long)]
        out: PathBuf,
    },
    /// Sample the pyramid on synthetic conditions and report every level's output and its time.
    Sample {
        #[arg(long, default_value = "small")]
        config: String,
        /// A checkpoint directory (default: freshly initialised weights).
        #[arg(long)]
        checkpoint: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Stop after this level (0-based).
        #[arg(long)]
        stop_after: Option<usize>,
        /// cpu (flex), gpu (wgpu; needs the `wgpu` feature) or ndarray (needs `ndarray`).
        #[arg(long, default_value = "cpu")]
        device: String,
        #[arg(long, default_value_t = 1)]
        batch: usize,
    },
}

pub fn run(args: Args, ctx: &Ctx) -> anyhow::Result<()> {
    match args.command {
        ModelCommand::Info { config } => {
            let config = PyramidConfig::named_or_file(&config)?;
            print!("{}", ModelInfo::of(&config));
            Ok(())
        }
        ModelCommand::Import {
            torch,
            torch_vae_norm,
            config,
            out,
        } => {
            let config = PyramidConfig::named_or_file(&config)?;
            let device = BackendKind::Flex.device()?;
            let (mut model, report) = torch_import::import_pyramid(&torch, &config, &device)?;
            let mut loaded = report.loaded;
            if let Some(path) = torch_vae_norm {
                let (vae_norm, r) = torch_import::import_vae_norm(&path, &config.vae_norm, &device)?;
                model.vae_norm = vae_norm;
                loaded += r.loaded;
            }
            checkpoint::save_pyramid(&model, &config, &out)?;
            if !ctx.quiet {
                println!("imported {loaded} tensors into {}", out.display());
            }
            Ok(())
        }
        ModelCommand::Sample {
            config,
            checkpoint: ckpt,
            seed,
            stop_after,
            device,
            batch,
        } => {
            let kind: BackendKind = device.parse()?;
            let device = kind.device()?;
            let config = PyramidConfig::named_or_file(&config)?;
            let model = match &ckpt {
                Some(dir) => checkpoint::load_pyramid(dir, &config, &device)?,
                None => config.init(&device),
            };
            let conds = synthetic_conditions(&config, batch, &device);
            let mut options = SampleOptions::seed(seed);
            options.stop_after = stop_after;
            let t = Instant::now();
            let out = model.sample(&conds, options)?;
            let uv = out.uv.clone().into_data();
            let secs = t.elapsed().as_secs_f64();
            for (i, level) in out.levels.iter().enumerate() {
                let [_, _, h, w] = level.dims();
                let mean_abs = level.clone().abs().mean().into_scalar::<f32>();
                println!("level {i} ({h}x{w}): mean |xyz| {mean_abs:.5}");
            }
            let v = uv.try_to_vec::<f32>().unwrap_or_default();
            let sum: f64 = v.iter().map(|&x| x as f64).sum();
            println!(
                "uv {:?}: checksum {sum:.6}; {secs:.3} s on {kind} (batch {batch}, seed {seed})",
                out.uv.dims()
            );
            Ok(())
        }
    }
}

/// A synthetic garment: an ellipse-shaped mask on each atlas half and smooth coordinate images.
fn synthetic_conditions(config: &PyramidConfig, batch: usize, device: &Device) -> Conditions {
    let [h, w] = config.atlas;
    let mut mask = vec![0.0f32; h * w];
    let mut xyz = vec![0.0f32; 3 * h * w];
    for i in 0..h {
        for j in 0..w {
            let y = (i % (h / 2)) as f32 / (h / 2) as f32 - 0.5;
            let x = j as f32 / w as f32 - 0.5;
            if x * x / 0.16 + y * y / 0.09 < 1.0 {
                mask[i * w + j] = 1.0;
            }
            xyz[i * w + j] = x;
            xyz[h * w + i * w + j] = y;
            xyz[2 * h * w + i * w + j] = 0.1 * (x * 6.0).sin();
        }
    }
    let rep = |v: &[f32], c: usize| -> Tensor<4> {
        let data: Vec<f32> = (0..batch).flat_map(|_| v.iter().copied()).collect();
        Tensor::from_data(TensorData::new(data, [batch, c, h, w]), device)
    };
    let mask = rep(&mask, 1);
    let template = rep(&xyz, 3) * mask.clone();
    let body = rep(&xyz, 3).mul_scalar(0.9) * mask.clone();
    Conditions::new(config, template, body, mask)
}
