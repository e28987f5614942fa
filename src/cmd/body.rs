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
    /// Output: an animation cache, every frame with normals and UVs (.usdc .usda .usd with velocities,
    /// .glb, .pc2, or .obj: the folder NAME/ of NAME.NNNN.obj, as `drape run` writes it).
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
    use drape_stages::output::{Output, OutputKind};
    // The format first: a wrong one is refused before any work.
    let out = Output::among(a.out.clone(), &OutputKind::caches()).context("--out")?;
    let inputs: Vec<&Path> = [Some(a.motion.as_path()), a.body.as_deref()]
        .into_iter()
        .flatten()
        .collect();
    out.check_place(false, &inputs).context("--out")?;
    let m = motion::read_motion(&a.motion)?;
    let model = body::default_body::load_body(a.body.as_deref())?;
    let range = frame_range(a.frames.as_deref(), m.frames())?;
    let betas = if a.betas.is_empty() && model.joint_names.first().is_some_and(|n| n == "pelvis") {
        m.betas.clone().unwrap_or_default()
    } else {
        a.betas.clone()
    };
    model.check_betas(&betas).map_err(|e| {
        if a.betas.is_empty() {
            anyhow::anyhow!("{}: field `betas`: {e}", a.motion.display())
        } else {
            anyhow::anyhow!("--betas: {e}")
        }
    })?;
    let poses = retarget::retarget(&model, &betas, &m, range.clone())?;
    let fps = motion::standard_rate(m.fps as f64);
    write_body_cache(&a, &out, &model, &betas, &poses, range.start, fps)?;
    if !ctx.quiet {
        println!(
            "wrote {} frame(s) of {} ({fps} fps) to {}",
            poses.len(),
            a.motion.display(),
            a.out.display()
        );
    }
    Ok(())
}

/// The posed body as one animation cache: points and normals per frame, the atlas-derived UVs, and in
/// USD per-second velocities (central differences, one-sided at the ends).
fn write_body_cache(
    a: &PoseArgs,
    out: &drape_stages::output::Output,
    model: &body::BodyModel,
    betas: &[f32],
    poses: &[body::BodyPose],
    start: usize,
    fps: f64,
) -> anyhow::Result<()> {
    use drape_stages::formats::cache::{CacheMeta, MeshDesc, MeshFrame, MeshTopology, create_writer};
    use drape_stages::sinks::cache::{point_velocities, provenance, uv_set};
    let assets = drape_stages::garment::BodyAssets::new(model.clone());
    let usd = out.kind().usd_encoding().is_some();
    let meta = CacheMeta {
        root_name: "Drape".into(),
        provenance: provenance(&a.motion, [("body", model.name.clone())]),
        fps,
        start_frame: start as i64,
        meshes: vec![MeshDesc {
            name: "body".into(),
            topology: MeshTopology {
                uvs: assets.body_uv().map(uv_set),
                ..MeshTopology::triangles(model.num_vertices(), &model.faces)
            },
            has_normals: true,
            has_velocities: usd,
        }],
    };
    let posed: Vec<_> = poses.iter().map(|p| model.pose(betas, p).vertices).collect(); // [F][V] m
    let points: Vec<Vec<[f32; 3]>> = posed
        .iter()
        .map(|vs| vs.iter().map(|v| v.to_array()).collect())
        .collect();
    let mut w = create_writer(out, &meta, None)?;
    let written = (|| -> anyhow::Result<()> {
        for (i, p) in points.iter().enumerate() {
            let normals: Vec<[f32; 3]> = body::garment::mesh::vertex_normals(&posed[i], &model.faces)
                .iter()
                .map(|n| n.to_array())
                .collect();
            let velocities = usd.then(|| {
                point_velocities(
                    i.checked_sub(1).map(|k| &points[k][..]),
                    p,
                    points.get(i + 1).map(|q| &q[..]),
                    fps,
                )
            });
            w.write_frame(&[MeshFrame {
                normals: Some(&normals),
                velocities: velocities.as_deref(),
                ..MeshFrame::points(p)
            }])?;
        }
        Ok(())
    })();
    match written {
        Ok(()) => {
            w.finish()?;
            Ok(())
        }
        Err(e) => {
            w.abort();
            Err(e)
        }
    }
}
