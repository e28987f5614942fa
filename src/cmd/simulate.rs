//! `drape simulate`: simulate a garment on a motion with the reference cloth simulator (ground truth).

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context as _;
use drape_stages::body::default_body::load_body;
use drape_stages::formats::motion::read_motion;
use drape_stages::sim::SequenceConfig;
use drape_stages::simulate::{self, GarmentSpec, SimulateJob};

use super::Ctx;
use super::body::frame_range;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Motion file: AMASS .npz, .bvh, DeepMimic .txt, .gltf/.glb, CLOTH3D info.mat.
    #[arg(long)]
    pub motion: PathBuf,
    /// t-shirt | long-sleeve | shorts | trousers | skirt | dress, or a garment .obj (with its
    /// .garment.json from `drape garment`, or registered onto the body here).
    #[arg(long)]
    pub garment: String,
    /// Output cache (any case): .usdc, .usda, .usd, .glb, .pc2 or .obj (the folder NAME/ of NAME.NNNN.obj).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the posed body (in the same USD/GLB cache; beside a .pc2 as STEM.body.pc2).
    #[arg(long)]
    pub with_body: bool,
    /// cotton | denim | silk | leather.
    #[arg(long, default_value = "cotton")]
    pub fabric: String,
    /// Frames `A..B` of the motion (end exclusive); default all.
    #[arg(long)]
    pub frames: Option<String>,
    /// Body model (.dbody or SMPL .npz); default the embedded MakeHuman body.
    #[arg(long)]
    pub body: Option<PathBuf>,
    /// Also draw a PNG contact sheet of the draped frames (garment over body, front and side rows).
    #[arg(long)]
    pub preview: Option<PathBuf>,
    /// Frames on the --preview sheet, spread evenly over the run.
    #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u16).range(1..=64))]
    pub preview_frames: u16,
}

pub fn run(a: Args, ctx: &Ctx) -> anyhow::Result<()> {
    // No output may replace an input (`--motion walk.glb --out walk.glb`).
    let mut inputs: Vec<PathBuf> = [Some(a.motion.clone()), a.body.clone()].into_iter().flatten().collect();
    if let Ok(GarmentSpec::Obj(obj)) = GarmentSpec::parse(&a.garment) {
        inputs.push(drape_stages::body::garment::file::mask_path(&obj));
        inputs.push(obj);
    }
    let inputs: Vec<&std::path::Path> = inputs.iter().map(PathBuf::as_path).collect();
    if let Ok(out) = drape_stages::output::Output::among(a.out.clone(), &drape_stages::output::OutputKind::caches()) {
        out.check_place(a.with_body, &inputs).context("--out")?;
    }
    if let Some(p) = &a.preview
        && let Ok(out) = drape_stages::output::Output::new(p.clone())
    {
        out.check_place(false, &inputs).context("--preview")?;
    }
    let model = Arc::new(load_body(a.body.as_deref())?);
    let motion = Arc::new(read_motion(&a.motion)?);
    let frames = frame_range(a.frames.as_deref(), motion.frames())?;
    let fabric = simulate::fabric(&a.fabric)?;
    let spec = GarmentSpec::parse(&a.garment)?;
    let garment = Arc::new(simulate::load_garment(&model, &spec).with_context(|| format!("garment `{}`", a.garment))?);
    let vertices = garment.garment.num_vertices();
    let (graph, summary) = simulate::simulate_graph(SimulateJob {
        model,
        garment,
        motion: motion.clone(),
        frames: frames.clone(),
        fabric,
        config: SequenceConfig::default(),
        out: a.out.clone(),
        with_body: a.with_body,
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        preview: a.preview.clone().map(|p| (p, a.preview_frames as usize)),
    })?;
    let report = crate::progress::run_graph(graph, ctx, "simulate")?;
    let s = summary();
    let q = s.quality;
    if !ctx.quiet {
        let secs = report.wall.as_secs_f64();
        println!(
            "simulated {} ({vertices} vertices, {}) on {} frames {}..{} at {:.2} fps: {:.1} frames/s",
            spec.name(),
            a.fabric,
            a.motion.display(),
            frames.start,
            frames.end,
            motion.fps,
            q.frames as f64 / secs.max(1e-9)
        );
        println!(
            "quality: inside the body {:.3}% mean, {:.3}% worst frame; edge strain {:.2}% mean, {:.1}% max \
             (the template glued to the skin: {:.2}% mean); {:.1} substeps/frame",
            q.mean_inside_percent,
            q.max_inside_percent,
            q.mean_strain * 100.0,
            q.max_strain * 100.0,
            q.mean_glued_strain * 100.0,
            q.mean_substeps
        );
        for f in &s.files {
            println!("wrote {}", f.display());
        }
    }
    Ok(())
}
