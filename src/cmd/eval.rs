//! `drape eval`: drape a training set's validation motions through the drape graph and measure V2V,
//! Chamfer, collisions, area, edges, normals and jitter against the simulation.

use std::path::PathBuf;

use drape_stages::eval::{self, EvalJob};
use drape_stages::pyramids::choose_models;
use drape_stages::training_set::Split;

use super::Ctx;
use crate::progress::run_graph;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A trained model folder (one checkpoint, or body/ and skirt/); default the shipped weights.
    #[arg(long, conflicts_with = "baseline")]
    pub model: Option<PathBuf>,
    /// How each level's prediction is brought to the next resolution.
    #[arg(long, value_enum, default_value_t = super::Upscale::Learned)]
    pub upscale: super::Upscale,
    /// Measure the baseline (the template skinned with the body) instead.
    #[arg(long)]
    pub baseline: bool,
    /// The training set (`drape dataset build --out`); its source simulation is the reference.
    #[arg(long)]
    pub data: PathBuf,
    /// train or val.
    #[arg(long, default_value = "val")]
    pub split: String,
    /// Stop after this many pyramid levels.
    #[arg(long)]
    pub levels: Option<usize>,
    /// Latent seed of every sequence.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Only items whose id contains this.
    #[arg(long)]
    pub only: Option<String>,
    /// Write the report as markdown (.md) and JSON (.json) beside it: REPORT.md and REPORT.json.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Keep the drapes (PC2 with the body) in this folder; default a temporary one.
    #[arg(long)]
    pub keep: Option<PathBuf>,
    #[arg(long, default_value = "cpu")]
    pub device: String,
}

pub fn run(a: Args, ctx: &Ctx) -> anyhow::Result<()> {
    let split = Split::parse(&a.split).map_err(anyhow::Error::msg)?;
    if let Some(l) = a.levels {
        anyhow::ensure!(l >= 1, "--levels must be at least 1");
    }
    let (model, warning) = choose_models(
        a.baseline,
        a.model.as_deref(),
        &a.device,
        a.upscale == super::Upscale::Fill,
    )
    .map_err(anyhow::Error::msg)?;
    anyhow::ensure!(
        model.is_some() || a.baseline,
        "{}; give --model DIR or --baseline",
        warning.unwrap_or_default()
    );
    let tmp = tempfile::tempdir()?;
    let work = a.keep.clone().unwrap_or_else(|| tmp.path().to_path_buf());
    let report = eval::evaluate(
        &EvalJob {
            data: a.data.clone(),
            split,
            model,
            levels: a.levels,
            seed: a.seed,
            work,
            filter: a.only.clone(),
        },
        &ctx.cancel,
        |g| run_graph(g, ctx, "evaluating").map_err(|e| format!("{e:#}").into()),
    )
    .map_err(anyhow::Error::msg)?;
    let md = eval::markdown(&report);
    if let Some(p) = &a.report {
        let json = serde_json::to_string_pretty(&report)?;
        drape_stages::formats::atomic::write_bytes(&p.with_extension("md"), md.as_bytes())?;
        drape_stages::formats::atomic::write_bytes(&p.with_extension("json"), json.as_bytes())?;
    }
    if !ctx.quiet {
        print!("{md}");
    }
    Ok(())
}
