//! `drape uv`: write the atlas, encode a frame's UV images, measure UV round trips.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use drape_stages::body::default_body::load_body;
use drape_stages::body::garment::{self, GarmentKind, GarmentParams, Topology, TopologyKind, file, template};
use drape_stages::body::uv::preview::{PreviewKind, preview};
use drape_stages::body::uv::{UvAtlas, UvImage, encode, reconstruct, resample};
use drape_stages::body::{BodyModel, retarget};
use drape_stages::formats::image::{FloatImage, write_exr, write_png};
use drape_stages::formats::motion;

use super::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: UvCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum UvCommand {
    /// Write the front/back atlases of both topologies (body, skirt) with their pictures (NAME.png,
    /// NAME.anisotropy.png) and print their metrics.
    Atlas {
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        body: Option<PathBuf>,
    },
    /// Write one frame's UV images (EXR float32 with the mask in alpha, PNG for people).
    Encode {
        /// A garment OBJ with its NAME.garment.json beside it (or a built-in kind name).
        #[arg(long)]
        garment: String,
        /// Motion file: AMASS .npz, .bvh, DeepMimic .txt, .gltf/.glb.
        #[arg(long)]
        motion: PathBuf,
        #[arg(long, default_value_t = 0)]
        frame: usize,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        betas: Vec<f32>,
        #[arg(long)]
        body: Option<PathBuf>,
        /// Also write the lower pyramid resolutions (256×128, 128×64, 64×32).
        #[arg(long)]
        levels: bool,
    },
    /// Mesh → UV → mesh errors per garment and resolution (all built-ins, or the given garment OBJs).
    Roundtrip {
        /// Garment OBJs (with their .garment.json); default every built-in kind.
        garments: Vec<PathBuf>,
        #[arg(long)]
        body: Option<PathBuf>,
    },
}

pub fn run(args: Args, ctx: &Ctx) -> anyhow::Result<()> {
    match args.command {
        UvCommand::Atlas { out, body } => atlas(&out, body.as_deref(), ctx),
        UvCommand::Encode {
            garment,
            motion,
            frame,
            out,
            betas,
            body,
            levels,
        } => encode_cmd(&garment, &motion, frame, &out, &betas, body.as_deref(), levels, ctx),
        UvCommand::Roundtrip { garments, body } => roundtrip(&garments, body.as_deref()),
    }
}

struct Topologies {
    body: (Topology, UvAtlas),
    skirt: (Topology, UvAtlas),
}

impl Topologies {
    fn new(model: &BodyModel) -> anyhow::Result<Topologies> {
        let b = Topology::body(model);
        let s = garment::skirt::skirt_topology(model)?;
        let (ab, as_) = (UvAtlas::build(model, &b)?, UvAtlas::build(model, &s)?);
        Ok(Topologies {
            body: (b, ab),
            skirt: (s, as_),
        })
    }

    fn get(&self, k: TopologyKind) -> &(Topology, UvAtlas) {
        match k {
            TopologyKind::Body => &self.body,
            TopologyKind::Skirt => &self.skirt,
        }
    }
}

/// A garment by OBJ path or built-in kind name.
fn load_garment(spec: &str, model: &BodyModel, t: &Topologies) -> anyhow::Result<garment::Garment> {
    if let Some(kind) = GarmentKind::parse(spec) {
        let (topo, _) = t.get(kind.topology());
        return Ok(template::make(
            model,
            topo,
            kind,
            &GarmentParams::default_for(kind),
            &[],
        )?);
    }
    let path = Path::new(spec);
    let m = file::read_mask(path)?;
    Ok(file::read(path, &t.get(m.topology).0)?)
}

fn atlas(out: &Path, body: Option<&Path>, ctx: &Ctx) -> anyhow::Result<()> {
    let model = load_body(body)?;
    let t = Topologies::new(&model)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    for (topo, a) in [&t.body, &t.skirt] {
        let path = out.join(format!("{}.uvatlas", topo.kind.name()));
        drape_stages::formats::atomic::write_bytes(&path, &a.to_bytes())?;
        // Pictures beside it: rest position with the mesh drawn, and the distortion heat map.
        for (kind, suffix) in [(PreviewKind::Position, ""), (PreviewKind::Anisotropy, ".anisotropy")] {
            let img = preview(a, &topo.rest, &topo.faces, 2, kind);
            let rgb = FloatImage {
                height: img.height,
                width: img.width,
                channels: 3,
                data: img.data,
            };
            let png = out.join(format!("{}{suffix}.png", topo.kind.name()));
            write_png(&png, &rgb, [0.0; 3], [1.0; 3], Some(&img.mask), [255, 255, 255])?;
        }
        let m = a.metrics(&topo.rest, &topo.faces);
        if !ctx.quiet {
            println!(
                "{}: {} faces; pixels used {:.1}%; folded faces {}; overlapping pixels {}; anisotropy worst {:.1}, 99th percentile {:.2}, area-weighted mean {:.2}; area scale {:.3}..{:.2} of the median; vertices without UV {}",
                path.display(),
                m.faces,
                m.pixels_used * 100.0,
                m.folded_faces,
                m.overlap_pixels,
                m.worst_anisotropy,
                m.p99_anisotropy,
                m.mean_anisotropy,
                m.area_scale_min,
                m.area_scale_max,
                m.vertices_without_uv
            );
        }
    }
    Ok(())
}

/// PNG value ranges: positions in a 1.8 m box about the body, normals −1..1.
fn png_range(name: &str) -> ([f32; 3], [f32; 3]) {
    if name.contains("normals") {
        ([-1.0; 3], [1.0; 3])
    } else {
        ([-0.7, 0.0, -0.4], [0.7, 1.7, 0.4])
    }
}

fn write_image(out: &Path, name: &str, img: &UvImage) -> anyhow::Result<()> {
    // EXR: RGB = the values, A = the mask.
    let mut fi = FloatImage::new(img.height, img.width, 4);
    for i in 0..img.height * img.width {
        fi.data[i * 4..i * 4 + 3].copy_from_slice(&img.data[i * 3..i * 3 + 3]);
        fi.data[i * 4 + 3] = img.mask[i];
    }
    write_exr(&out.join(format!("{name}.exr")), &fi)?;
    let rgb = FloatImage {
        height: img.height,
        width: img.width,
        channels: 3,
        data: img.data.clone(),
    };
    let (lo, hi) = png_range(name);
    write_png(
        &out.join(format!("{name}.png")),
        &rgb,
        lo,
        hi,
        Some(&img.mask),
        [255, 255, 255],
    )?;
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn encode_cmd(
    spec: &str,
    motion_path: &Path,
    frame: usize,
    out: &Path,
    betas: &[f32],
    body: Option<&Path>,
    levels: bool,
    ctx: &Ctx,
) -> anyhow::Result<()> {
    let model = load_body(body)?;
    let t = Topologies::new(&model)?;
    let g = load_garment(spec, &model, &t)?;
    let m = motion::read_motion(motion_path)?;
    anyhow::ensure!(
        frame < m.frames(),
        "{}: frame {frame} is past the motion's {} frames",
        motion_path.display(),
        m.frames()
    );
    let pose = retarget::retarget(&model, betas, &m, frame..frame + 1)?.remove(0);
    let (topo, atlas) = t.get(g.topology);
    let enc = encode::encode_frame(&model, topo, atlas, &g, betas, &pose, None);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    for (name, img) in &enc.images {
        write_image(out, name, img)?;
        if levels {
            for &(h, w) in &UvImage::LEVELS[1..] {
                write_image(out, &format!("{name}_{h}x{w}"), &resample::downscale(img, h, w))?;
            }
        }
    }
    if !ctx.quiet {
        println!(
            "wrote {} UV images of `{}` ({} topology) at frame {frame} of {} to {}",
            enc.images.len(),
            g.name,
            topo.kind.name(),
            motion_path.display(),
            out.display()
        );
    }
    Ok(())
}

fn roundtrip(paths: &[PathBuf], body: Option<&Path>) -> anyhow::Result<()> {
    let model = load_body(body)?;
    let t = Topologies::new(&model)?;
    let garments: Vec<garment::Garment> = if paths.is_empty() {
        template::KINDS
            .iter()
            .map(|k| load_garment(k.name(), &model, &t))
            .collect::<anyhow::Result<_>>()?
    } else {
        paths
            .iter()
            .map(|p| load_garment(&p.to_string_lossy(), &model, &t))
            .collect::<anyhow::Result<_>>()?
    };
    println!(
        "mesh -> UV (512x256) -> downscale -> mesh, errors in mm (bilinear read | least-squares inverse of the rasterisation)"
    );
    println!(
        "{:<14} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "garment", "verts", "H x W", "bil mean", "bil max", "lsq mean", "lsq max"
    );
    for g in &garments {
        let (_, atlas) = t.get(g.topology);
        for r in reconstruct::roundtrip(atlas, g, &g.rest) {
            println!(
                "{:<14} {:>6} {:>9} {:>9.3} {:>9.2} {:>9.3} {:>9.2}",
                g.name,
                g.num_vertices(),
                format!("{}x{}", r.height, r.width),
                r.bilinear_mean * 1e3,
                r.bilinear_max * 1e3,
                r.lsq_mean * 1e3,
                r.lsq_max * 1e3
            );
        }
    }
    Ok(())
}
