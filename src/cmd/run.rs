//! `drape run`: drape one motion with one garment (or K samples of it) into animation caches.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use drape_stages::body::default_body::load_body;
use drape_stages::config::{self, DrapeSettings, RunConfig};
use drape_stages::drape;
use drape_stages::garment::GarmentSpec;
use drape_stages::graph_file::{GraphFile, GraphShape};
use drape_stages::output::Output;
use drape_stages::report::{self, GivenThresholds, Limit, Thresholds};
use drape_stages::sequence::{FrameRange, RateChange, SequenceSpec};
use drape_stages::summary;

use super::Ctx;
use crate::progress::run_graph;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Motion file: AMASS .npz, .bvh, DeepMimic .txt, .gltf/.glb, CLOTH3D info.mat.
    #[arg(long)]
    pub motion: PathBuf,
    /// Body model (.dbody or SMPL .npz); default the embedded MakeHuman body.
    #[arg(long)]
    pub body: Option<PathBuf>,
    /// A built-in garment (t-shirt, long-sleeve, shorts, trousers, skirt, dress) or an OBJ: registered
    /// (with NAME.garment.json beside it) or a raw rest-pose mesh, registered now.
    #[arg(long)]
    pub garment: String,
    /// Fit a raw garment OBJ made elsewhere onto the body first, as `drape garment fit` does (units,
    /// axes, pose found; not its size). Named for the garment, not `--fit`: the garment spec's
    /// `KIND:FIT` already means the ease (`t-shirt:loose`).
    #[arg(long)]
    pub fit_garment: bool,
    #[command(flatten)]
    pub mode: ModeArgs,
    /// A graph file: the stages, their workers and settings, external-process stages
    /// (samples/graphs/drape.toml is the graph these flags build). It owns the stage settings, so
    /// --levels, --upscale, --push-out-mm, --no-push-out, --clip-frames and --preview-frames go with
    /// it; a graph without a network stage drapes the baseline.
    #[arg(long, value_name = "GRAPH.toml",
          conflicts_with_all = ["levels", "upscale", "push_out_mm", "no_push_out", "clip_frames", "preview_frames"])]
    pub config: Option<PathBuf>,
    /// Output file(s); the extension (any case) picks the format: .usdc .usda .usd .glb .pc2 .obj (a
    /// folder of per-frame OBJs) .png (a preview contact sheet). Repeat for several.
    #[arg(long, required = true)]
    pub out: Vec<PathBuf>,
    /// Seed of the latents (fixed over the sequence).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write K different drapes (seeds S, S+1, ...) as NAME_s0.EXT, NAME_s1.EXT, ...
    #[arg(long, default_value_t = 1)]
    pub samples: usize,
    /// Frames `A..B` of the motion (end exclusive, counted at --fps where given); default all.
    #[arg(long)]
    pub frames: Option<String>,
    /// Write the caches at this frame rate: the motion resampled to it over the same time span
    /// (slerp of the joint rotations), e.g. 60 fps capture for a 24 fps shot.
    #[arg(long, value_name = "FPS")]
    pub fps: Option<f64>,
    /// With --fps: keep the motion's frames and play them at that rate instead (slow or fast motion).
    #[arg(long, requires = "fps")]
    pub retime: bool,
    /// Add the posed body to the caches as a second mesh.
    #[arg(long)]
    pub with_body: bool,
    #[command(flatten)]
    pub output: OutputArgs,
    #[command(flatten)]
    pub report: ReportArgs,
}

/// The quality report and the thresholds of its verdict.
#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// Write a quality report (JSON): per shot and frame the share of garment vertices inside the body
    /// before and after the push-out, edge strain against the template and the garment's acceleration
    /// beside the body's; per shot means, maxima and a verdict. A failed verdict exits with status 3
    /// (the caches are still written).
    #[arg(long, value_name = "FILE.json")]
    pub report: Option<PathBuf>,
    /// Verdict: most garment vertices inside the body after the push-out in any frame, % ("off": no check).
    #[arg(long, value_name = "PCT|off", value_parser = str::parse::<Limit>)]
    pub max_inside_pct: Option<Limit>,
    /// Verdict: most mean edge strain against the template over the shot, %.
    #[arg(long, value_name = "PCT|off", value_parser = str::parse::<Limit>)]
    pub max_mean_strain_pct: Option<Limit>,
    /// Verdict: most strain of any edge in any frame, % (default off: the built-in templates' smallest
    /// edges are a few mm, and their strain spikes even in the simulation).
    #[arg(long, value_name = "PCT|off", value_parser = str::parse::<Limit>)]
    pub max_edge_strain_pct: Option<Limit>,
    /// Verdict: most jitter (the garment's mean vertex acceleration minus the body's), m/s².
    #[arg(long, value_name = "M/S²|off", value_parser = str::parse::<Limit>)]
    pub max_jitter: Option<Limit>,
}

impl ReportArgs {
    pub fn given(&self) -> GivenThresholds {
        GivenThresholds {
            max_inside_pct: self.max_inside_pct,
            max_mean_strain_pct: self.max_mean_strain_pct,
            max_edge_strain_pct: self.max_edge_strain_pct,
            max_jitter: self.max_jitter,
        }
    }

    pub fn thresholds(&self) -> Thresholds {
        self.given().resolve()
    }

    /// The report path checked before any work: a .json file in an existing folder, not one of the
    /// outputs.
    pub fn check(&self, outputs: &[PathBuf]) -> anyhow::Result<()> {
        let Some(p) = &self.report else { return Ok(()) };
        anyhow::ensure!(
            p.extension().is_some_and(|e| e.eq_ignore_ascii_case("json")),
            "--report {}: the quality report is JSON; name it FILE.json",
            p.display()
        );
        let parent = p
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        anyhow::ensure!(
            parent.is_dir(),
            "--report {}: the folder {} does not exist",
            p.display(),
            parent.display()
        );
        anyhow::ensure!(
            !outputs.iter().any(|o| o == p),
            "--report {}: the same path is also an --out",
            p.display()
        );
        Ok(())
    }

    /// Write the report of the completed shots; a failed verdict is a [`super::QualityFailed`] error.
    pub fn write(&self, done: &[drape_stages::sinks::CompletedSequence], quiet: bool) -> anyhow::Result<()> {
        let Some(path) = &self.report else { return Ok(()) };
        super::write_report(&report::report(done, &self.thresholds()), path, quiet)
    }
}

/// How the garment is draped: the network (and how much of it), or the skinned template.
#[derive(clap::Args, Debug)]
pub struct ModeArgs {
    /// Trained pyramid checkpoint folder (one checkpoint, or body/ and skirt/ checkpoints inside).
    #[arg(long, conflicts_with = "baseline")]
    pub model: Option<PathBuf>,
    /// Skin the template without the network (the paper's baseline).
    #[arg(long)]
    pub baseline: bool,
    /// Run only the first N pyramid levels (detail control).
    #[arg(long)]
    pub levels: Option<usize>,
    /// Where the network runs: cpu, or gpu (a build with `--features drape-model/wgpu`).
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// How each level's prediction is brought to the next resolution.
    #[arg(long, value_enum, default_value_t = super::Upscale::Learned)]
    pub upscale: super::Upscale,
    /// Body shape coefficients (default: the mean shape).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub betas: Vec<f32>,
}

/// How outputs are written.
#[derive(clap::Args, Debug)]
pub struct OutputArgs {
    /// Write USD caches as value clips of N frames (for long shots); default one layer.
    #[arg(long)]
    pub clip_frames: Option<usize>,
    /// Leave garment vertices that end up inside the body where they are.
    #[arg(long)]
    pub no_push_out: bool,
    /// Distance the push-out leaves between a pushed vertex and the body, mm.
    #[arg(long, default_value_t = 4.0)]
    pub push_out_mm: f32,
    /// Frames on each preview sheet (.png outputs).
    #[arg(long, default_value_t = 8)]
    pub preview_frames: usize,
}

impl ModeArgs {
    /// The run's settings from the flags (checked by [`DrapeSettings::validate`], with the job
    /// file's bounds).
    pub fn settings(&self, body: Option<&Path>, with_body: bool, output: &OutputArgs) -> DrapeSettings {
        DrapeSettings {
            baseline: self.baseline,
            model: self.model.clone(),
            levels: self.levels,
            upscale: match self.upscale {
                super::Upscale::Learned => config::Upscale::Learned,
                super::Upscale::Fill => config::Upscale::Fill,
            },
            body: body.map(Path::to_path_buf),
            betas: self.betas.clone(),
            with_body,
            clip_frames: output.clip_frames,
            push_out: !output.no_push_out,
            push_out_mm: output.push_out_mm,
            preview_frames: output.preview_frames,
            report: false,
            after_skin: drape_stages::graph_file::default_after_skin(),
        }
    }
}

/// `DIR/name.ext` → `DIR/name_s{k}.ext`.
fn sample_path(p: &Path, k: usize) -> PathBuf {
    let stem = p
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match p.extension() {
        Some(e) => format!("{stem}_s{k}.{}", e.to_string_lossy()),
        None => format!("{stem}_s{k}"),
    };
    p.with_file_name(name)
}

pub fn run(a: Args, ctx: &Ctx) -> anyhow::Result<()> {
    super::check_input_file("--motion", &a.motion)?;
    let outputs = a
        .out
        .iter()
        .map(|p| Output::new(p.clone()).context("--out"))
        .collect::<anyhow::Result<Vec<Output>>>()?;
    let mut garment = GarmentSpec::parse(&a.garment)?;
    let frames = match &a.frames {
        Some(s) => FrameRange::parse(s).map_err(anyhow::Error::msg).context("--frames")?,
        None => FrameRange::default(),
    };
    a.report.check(&a.out)?;
    let rate = a.fps.map(|fps| RateChange { fps, retime: a.retime });
    if let Some(r) = &rate {
        r.check().map_err(anyhow::Error::msg).context("--fps")?;
    }
    // A raw OBJ, after the cheap checks and before anything slow: fitted now with --fit-garment, else checked (milliseconds) so a
    // mesh in centimetres or off the body is refused at once.
    let _fitted_dir = match &garment {
        GarmentSpec::Obj(p) if a.fit_garment && !drape_stages::body::garment::file::mask_path(p).is_file() => {
            let dir = tempfile::tempdir().context("a folder for the fitted garment")?;
            let out = dir.path().join(format!("{}.obj", garment.name()));
            let model = load_body(a.body.as_deref())?;
            let opts = drape_stages::sim::fit::FitOptions {
                threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
                ..Default::default()
            };
            super::garment::fit_cmd(p, &out, &model, &opts, ctx)?;
            garment = GarmentSpec::Obj(out);
            Some(dir)
        }
        GarmentSpec::Obj(p) => {
            drape_stages::garment::check_unfitted(p)?;
            None
        }
        GarmentSpec::Kind(..) => None,
    };
    let mut drape = a.mode.settings(a.body.as_deref(), a.with_body, &a.output);
    drape.report = a.report.report.is_some();
    let flags = |e: config::ConfigError| anyhow::anyhow!(e.for_flags());
    drape.validate().map_err(flags)?;
    config::check_samples(a.samples, drape.baseline).map_err(flags)?;
    let motion_name = a
        .motion
        .file_stem()
        .map_or_else(|| "motion".into(), |s| s.to_string_lossy().into_owned());
    let specs: Vec<SequenceSpec> = (0..a.samples)
        .map(|k| SequenceSpec {
            name: if a.samples == 1 {
                format!("{motion_name}_{}", garment.name())
            } else {
                format!("{motion_name}_{}_s{k}", garment.name())
            },
            motion: a.motion.clone(),
            garment: garment.clone(),
            frames,
            seed: a.seed + k as u64,
            rate,
            outputs: if a.samples == 1 {
                outputs.clone()
            } else {
                outputs.iter().map(|o| o.with_path(sample_path(o, k))).collect()
            },
        })
        .collect();
    let mut config = RunConfig {
        sequences: specs,
        drape,
        device: a.mode.device.clone(),
        thresholds: a.report.given(),
        clean_temporaries: true,
        graph: GraphShape::default(),
    };
    if let Some(path) = &a.config {
        let g = GraphFile::read(path).context("--config")?;
        g.apply(&mut config).map_err(flags)?;
    }
    let prepared = config.prepare().map_err(flags)?;
    if let (Some(w), false) = (&prepared.warning, ctx.quiet) {
        eprintln!("warning: {w}");
    }
    anyhow::ensure!(
        a.samples == 1 || prepared.run.model.is_some(),
        "--samples {}: the baseline is deterministic, so every sample would be the same drape; give --model",
        a.samples
    );
    let mode = if prepared.run.model.is_some() {
        "model"
    } else {
        "baseline"
    };
    let run = drape::build(config.sequences, prepared.run, &prepared.graph, None)?;
    let report = run_graph(run.graph, ctx, "draping")?;
    let log = run.log.lock().expect("run log");
    if let Some(e) = log.failed.first() {
        anyhow::bail!("{e}");
    }
    if !ctx.quiet {
        for s in &log.started {
            println!("{}: draped with the {}", s.name, s.draped_with);
            if let Some((mean, max)) = s.registration {
                println!(
                    "{}: garment registered on the body, error mean {:.2} mm, max {:.2} mm",
                    s.name,
                    mean * 1e3,
                    max * 1e3
                );
            }
        }
        print!("{}", summary::table(&run.completion.completed()));
        println!(
            "{mode} mode: {:.1} frames/s over {:.2} s",
            report.frames_per_second(),
            report.wall.as_secs_f64()
        );
    }
    a.report.write(&run.completion.completed(), ctx.quiet)
}
