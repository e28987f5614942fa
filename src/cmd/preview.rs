//! `drape preview`: render posed frames of a motion to a PNG contact sheet (front row, side row).

use std::path::PathBuf;

use anyhow::Context as _;
use drape_stages::body::{self, retarget};
use drape_stages::formats::motion;

use super::Ctx;
use super::body::frame_range;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Motion file: AMASS .npz, .bvh, DeepMimic .txt, .gltf/.glb, CLOTH3D info.mat.
    #[arg(long)]
    pub motion: PathBuf,
    /// Frames `A..B` to sample from (end exclusive); default all.
    #[arg(long)]
    pub frames: Option<String>,
    /// Number of frames on the sheet, evenly spread over the range.
    #[arg(long, default_value_t = 8)]
    pub count: usize,
    /// Body model (.dbody or SMPL .npz); default the embedded MakeHuman body.
    #[arg(long)]
    pub body: Option<PathBuf>,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(a: Args, ctx: &Ctx) -> anyhow::Result<()> {
    let m = motion::read_motion(&a.motion)?;
    let model = body::default_body::load_body(a.body.as_deref())?;
    let range = frame_range(a.frames.as_deref(), m.frames())?;
    anyhow::ensure!(a.count >= 1, "--count must be at least 1");
    let n = a.count.min(range.len());
    let picks: Vec<usize> = (0..n)
        .map(|i| range.start + i * (range.len() - 1) / (n - 1).max(1))
        .collect();
    let r = retarget::Retargeter::new(&model, &[], &m)?;
    let posed: Vec<_> = picks.iter().map(|&f| model.pose(&[], &r.pose(&m, f))).collect();
    let facing = posed
        .first()
        .and_then(|p| p.joint_rotations.first().copied())
        .unwrap_or_default();
    let sheet = body::preview::contact_sheet(&posed, &model.faces, facing);
    sheet
        .write_png(&a.out)
        .with_context(|| format!("rendering {}", a.out.display()))?;
    if !ctx.quiet {
        println!(
            "wrote {} (frames {:?}; top row front, bottom row side)",
            a.out.display(),
            picks
        );
    }
    Ok(())
}
