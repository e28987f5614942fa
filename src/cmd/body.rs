//! `drape body`: build the default body from MakeHuman assets, pose it on a motion.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use drape_stages::body::{self, makehuman, retarget};
use drape_stages::formats::motion;

use super::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: BodyCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum BodyCommand {
    /// Build the default body (`.dbody`) from the CC0 MakeHuman assets.
    Build {
        /// The MakeHuman asset folder (base.obj, rig.cmu_mb.json, weights, targets/).
        #[arg(long)]
        from: PathBuf,
        /// Output folder; gets default.dbody and the CC0 notice.
        #[arg(long)]
        out: PathBuf,
        /// Number of shape coefficients.
        #[arg(long, default_value_t = 10)]
        betas: usize,
        /// Random slider settings the shape PCA runs over.
        #[arg(long, default_value_t = 240)]
        samples: usize,
    },
    /// Pose the body on a motion and write OBJ frames.
    Pose(PoseArgs),
}

#[derive(clap::Args, Debug)]
pub struct PoseArgs {
    /// Motion file: AMASS .npz, .bvh, DeepMimic .txt, .gltf/.glb, CLOTH3D info.mat.
    #[arg(long)]
    pub motion: PathBuf,
    /// Frames `A..B` (end exclusive); default all.
    #[arg(long)]
    pub frames: Option<String>,
    /// Body model (.dbody or SMPL .npz); default the embedded MakeHuman body.
    #[arg(long)]
    pub body: Option<PathBuf>,
    /// Shape coefficients, comma-separated; default the motion's betas if the body is SMPL, else 0.
    #[arg(long, value_delimiter = ',')]
    pub betas: Vec<f32>,
    /// Output OBJ; with several frames `NAME_0000.obj`, ... beside it.
    #[arg(long)]
    pub out: PathBuf,
}

/// Parse `A..B` (either side may be omitted) against a frame count.
pub fn frame_range(spec: Option<&str>, frames: usize) -> anyhow::Result<std::ops::Range<usize>> {
    let Some(s) = spec else { return Ok(0..frames) };
    let (a, b) = s
        .split_once("..")
        .with_context(|| format!("--frames `{s}`: expected A..B"))?;
    let a: usize = if a.is_empty() {
        0
    } else {
        a.parse().with_context(|| format!("--frames `{s}`: bad start"))?
    };
    let b: usize = if b.is_empty() {
        frames
    } else {
        b.parse().with_context(|| format!("--frames `{s}`: bad end"))?
    };
    anyhow::ensure!(
        a < b && b <= frames,
        "--frames {a}..{b} is empty or outside the motion's {frames} frames"
    );
    Ok(a..b)
}

pub fn run(args: Args, ctx: &Ctx) -> anyhow::Result<()> {
    match args.command {
        BodyCommand::Build {
            from,
            out,
            betas,
            samples,
        } => build(&from, &out, betas, samples, ctx),
        BodyCommand::Pose(p) => pose(p, ctx),
    }
}

fn build(from: &Path, out: &Path, betas: usize, samples: usize, ctx: &Ctx) -> anyhow::Result<()> {
    anyhow::ensure!(
        betas >= 1 && samples >= betas,
        "--samples must be at least --betas (≥ 1)"
    );
    let t0 = std::time::Instant::now();
    let opts = makehuman::BuildOptions {
        betas,
        samples,
        ..Default::default()
    };
    let (model, prov, rep) = makehuman::build(from, &opts)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let path = out.join("default.dbody");
    body::file::write(&path, &model, &prov)?;
    let licence = from.join("LICENSE-CC0.md");
    if licence.exists() {
        std::fs::copy(&licence, out.join("LICENSE-CC0.md"))
            .with_context(|| format!("copying {}", licence.display()))?;
    }
    if !ctx.quiet {
        println!(
            "wrote {} ({} bytes) in {:.1} s",
            path.display(),
            std::fs::metadata(&path)?.len(),
            t0.elapsed().as_secs_f32()
        );
        println!(
            "  vertices {}  triangles {}  joints {}  betas {}  height {:.3} m",
            rep.vertices, rep.triangles, rep.joints, model.num_betas, rep.height_m
        );
        println!(
            "  shape PCA over {} samples: {:.2}% variance explained, max residual {:.1} mm",
            rep.samples,
            rep.explained_variance * 100.0,
            rep.max_shape_residual_m * 1e3
        );
        println!(
            "  joint regressor error: mean {:.2} mm, max {:.2} mm",
            rep.regressor_mean_m * 1e3,
            rep.regressor_max_m * 1e3
        );
        println!("  skinning: 4 influences, max dropped weight {:.3}", rep.dropped_weight);
    }
    Ok(())
}

fn pose(a: PoseArgs, ctx: &Ctx) -> anyhow::Result<()> {
    let m = motion::read_motion(&a.motion)?;
    let model = body::default_body::load_body(a.body.as_deref())?;
    let range = frame_range(a.frames.as_deref(), m.frames())?;
    let betas = if a.betas.is_empty() && model.joint_names.first().is_some_and(|n| n == "pelvis") {
        m.betas.clone().unwrap_or_default()
    } else {
        a.betas.clone()
    };
    let poses = retarget::retarget(&model, &betas, &m, range.clone())?;
    let many = poses.len() > 1;
    for (f, p) in range.zip(&poses) {
        let posed = model.pose(&betas, p);
        let path = if many {
            let stem = a
                .out
                .file_stem()
                .map_or("frame".into(), |s| s.to_string_lossy().into_owned());
            a.out.with_file_name(format!("{stem}_{f:04}.obj"))
        } else {
            a.out.clone()
        };
        let note = format!("drape body pose: {} frame {f} on {}", a.motion.display(), model.name);
        body::obj::write_obj(&path, &posed.vertices, &model.faces, &note)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if !ctx.quiet {
        println!(
            "wrote {} frame(s) of {} ({:.1} fps) to {}",
            poses.len(),
            a.motion.display(),
            m.fps,
            a.out.display()
        );
    }
    Ok(())
}
