//! `drape garment`: make built-in garment templates, register a garment OBJ, fit one made elsewhere.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use drape_stages::body::BodyModel;
use drape_stages::body::default_body::load_body;
use drape_stages::body::garment::foreign::{self, PoseChoice, Units, UpAxis};
use drape_stages::body::garment::{
    self, Fit, Garment, GarmentKind, GarmentParams, Topology, TopologyKind, ease, file, mesh, register, template,
};
use drape_stages::sim::fit::{self, FitOptions, FitProgress, FitReport};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: GarmentCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum GarmentCommand {
    /// Make a built-in garment (t-shirt, long-sleeve, shorts, trousers, skirt, dress, or `all`) as
    /// NAME.obj + NAME.garment.json.
    Make(MakeArgs),
    /// Register your own garment OBJ (rest pose, metres, on the default body) onto the body topology.
    Register(RegisterArgs),
    /// Fit a garment made elsewhere (another tool's units or axes, a T-pose, another avatar's size) onto
    /// the default body: units, axes, facing, height and pose found, settled on the body by the
    /// simulator, unposed and registered. Writes NAME.obj + NAME.garment.json (what `drape run
    /// --garment NAME.obj` drapes), NAME.fit.json (the report) and NAME.fit.png (before and after).
    Fit(FitArgs),
}

#[derive(clap::Args, Debug)]
pub struct FitArgs {
    /// The garment: .obj, .gltf or .glb.
    pub input: PathBuf,
    /// The fitted garment, NAME.obj (its mask, report and preview go beside it).
    #[arg(long)]
    pub out: PathBuf,
    /// The file's units: m, cm, mm, or auto (from its size: a garment is 0.3-2.5 m across).
    #[arg(long, default_value = "auto")]
    pub units: String,
    /// The file's up axis: Y (glTF, Maya, Marvelous Designer, CLO), Z (Blender, 3ds Max), or auto.
    #[arg(long, default_value = "auto")]
    pub up: String,
    /// The arms' pose it was made in: a (our rest A-pose), t (T-pose), or auto (from the sleeves).
    #[arg(long, default_value = "auto", value_parser = parse_pose)]
    pub pose: PoseChoice,
    /// Fit its size too (a uniform scale): garments are made for a size, so off unless asked. The fitted
    /// size assumes the garment rests on the shoulders or a waistband; for one that rests on neither
    /// (a strapless dress) give --avatar-height instead.
    #[arg(long, conflicts_with = "avatar_height")]
    pub allow_scale: bool,
    /// The height of the avatar it was made on (1.86, 1.86m, 186cm, 1860mm): the garment is scaled by
    /// the default body's height over it, exactly, before it is placed.
    #[arg(long, value_parser = parse_height)]
    pub avatar_height: Option<f32>,
    #[arg(long)]
    pub body: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct MakeArgs {
    /// t-shirt | long-sleeve | shorts | trousers | skirt | dress | all
    pub kind: String,
    #[arg(long)]
    pub out: PathBuf,
    /// Sleeve end along the arm (0 shoulder .. 1 wrist).
    #[arg(long)]
    pub sleeve: Option<f32>,
    /// Tops: hem above the hips joint, metres; bottoms, skirts, dresses: hem along the leg (0 hip .. 1 ankle).
    #[arg(long, allow_hyphen_values = true)]
    pub hem: Option<f32>,
    /// Waistband above the hips joint, metres.
    #[arg(long, allow_hyphen_values = true)]
    pub waist: Option<f32>,
    /// Neckline depth below the neck joint, metres.
    #[arg(long)]
    pub neckline: Option<f32>,
    /// How it fits: skin (the body pushed out by the looseness alone), fitted, regular, loose.
    #[arg(long, default_value = "regular", value_parser = parse_fit)]
    pub fit: Fit,
    /// The least gap from the body, metres (with `--fit skin` the whole offset).
    #[arg(long)]
    pub looseness: Option<f32>,
    /// Shape coefficients, comma-separated (the OBJ is written in this shape).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub betas: Vec<f32>,
    /// Body model (.dbody or SMPL .npz); default the embedded MakeHuman body.
    #[arg(long)]
    pub body: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct RegisterArgs {
    /// The garment OBJ.
    #[arg(long)]
    pub obj: PathBuf,
    /// Output folder for NAME.obj + NAME.garment.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Garment name; default the OBJ's file stem.
    #[arg(long)]
    pub name: Option<String>,
    #[arg(long)]
    pub body: Option<PathBuf>,
}

pub fn run(args: Args, ctx: &Ctx) -> anyhow::Result<()> {
    match args.command {
        GarmentCommand::Make(a) => make(a, ctx),
        GarmentCommand::Register(a) => register_cmd(a, ctx),
        GarmentCommand::Fit(a) => {
            let opts = FitOptions {
                units: parse_units(&a.units).map_err(anyhow::Error::msg).context("--units")?,
                up: parse_up(&a.up).map_err(anyhow::Error::msg).context("--up")?,
                pose: a.pose,
                allow_scale: a.allow_scale,
                avatar_height: a.avatar_height,
                threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
                ..FitOptions::default()
            };
            let model = load_body(a.body.as_deref())?;
            fit_cmd(&a.input, &a.out, &model, &opts, ctx).map(|_| ())
        }
    }
}

/// A body height, metres: a number with `m`, `cm` or `mm`, or a bare number of metres (0.5-3: a bare
/// 186 is refused rather than read as 186 m).
fn parse_height(s: &str) -> Result<f32, String> {
    let t = s.trim();
    let (num, unit) = match t.find(|c: char| c.is_ascii_alphabetic()) {
        Some(i) => t.split_at(i),
        None => (t, ""),
    };
    // The units `--units` reads, so that both flags take the same spellings.
    let scale = match unit.trim() {
        "" => 1.0,
        u => Units::parse(u)
            .ok_or_else(|| format!("unknown unit `{u}` in `{s}` (m, cm, mm)"))?
            .metres(),
    };
    let v: f32 = num
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a height (e.g. 1.86, 186cm)"))?;
    let m = v * scale;
    if !m.is_finite() || !(0.5..=3.0).contains(&m) {
        return Err(if unit.is_empty() {
            format!("{s} m is no avatar's height: give its unit (e.g. {s}cm)")
        } else {
            format!("{s} is no avatar's height (0.5-3 m)")
        });
    }
    Ok(m)
}

fn parse_units(s: &str) -> Result<Option<Units>, String> {
    if s == "auto" {
        return Ok(None);
    }
    Units::parse(s)
        .map(Some)
        .ok_or_else(|| format!("unknown units `{s}` (m, cm, mm, auto)"))
}

fn parse_up(s: &str) -> Result<Option<UpAxis>, String> {
    if s == "auto" {
        return Ok(None);
    }
    UpAxis::parse(s)
        .map(Some)
        .ok_or_else(|| format!("unknown up axis `{s}` (Y, Z, auto)"))
}

fn parse_pose(s: &str) -> Result<PoseChoice, String> {
    PoseChoice::parse(s).ok_or_else(|| format!("unknown pose `{s}` (auto, a, t)"))
}

/// `drape garment fit` (and `drape run --fit-garment`): fit `input` onto `model` and write `out`
/// (NAME.obj) with its mask, `NAME.fit.json` and `NAME.fit.png`. Everything is checked and computed
/// before the first file is written; each file is written under a temporary name and renamed.
pub fn fit_cmd(input: &Path, out: &Path, model: &BodyModel, opts: &FitOptions, ctx: &Ctx) -> anyhow::Result<FitReport> {
    anyhow::ensure!(
        out.extension().is_some_and(|e| e.eq_ignore_ascii_case("obj")),
        "--out {}: the fitted garment is an OBJ; name it NAME.obj",
        out.display()
    );
    let name = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    drape_stages::formats::names::check_file_name("garment name", &name)?;
    let dir = out
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    anyhow::ensure!(
        dir.is_dir(),
        "--out {}: the folder {} does not exist",
        out.display(),
        dir.display()
    );
    let same = |p: &Path| std::fs::canonicalize(p).ok();
    anyhow::ensure!(
        !(out.exists() && same(out) == same(input)),
        "{}: --out is the input itself; give another name",
        input.display()
    );
    let mesh = foreign::read::read(input)?;
    // Milliseconds: a mesh no unit makes a garment is refused before any heavy work.
    let units = fit::check_units(&mesh, opts.units)?;
    let say = |s: String| {
        if !ctx.quiet {
            eprintln!("{s}");
        }
    };
    say(format!(
        "{}: {} vertices, {} triangles; repairs: {}; units {}{}",
        input.display(),
        mesh.vertices.len(),
        mesh.faces.len(),
        mesh.repair,
        units.name(),
        if opts.units.is_some() {
            " (given)"
        } else {
            " (from its size)"
        }
    ));
    let draw = !ctx.quiet && std::io::stderr().is_terminal();
    let mut bar: Option<ProgressBar> = None;
    let mut on_progress = |p: FitProgress| match p {
        FitProgress::Phase(what) => {
            if let Some(b) = bar.take() {
                b.finish_and_clear();
            }
            say(format!("  {what}"));
        }
        FitProgress::Step { done, total } if draw => {
            let b = bar.get_or_insert_with(|| {
                let b = ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr());
                b.set_style(
                    ProgressStyle::with_template("  simulating [{elapsed_precise}] {wide_bar} {pos}/{len} steps")
                        .expect("static template"),
                );
                b
            });
            b.set_position(done as u64);
        }
        FitProgress::Step { .. } => {}
    };
    let fitted = fit::fit(model, &mesh, &name, opts, &mut on_progress)?;
    if let Some(b) = bar.take() {
        b.finish_and_clear();
    }
    let r = &fitted.registration;
    let uv = fitted.uv.as_ref().map(|u| {
        drape_stages::body::uv::texture::transfer(&fitted.unposed, &fitted.faces, u, &r.garment.rest, &r.garment.faces)
    });
    // Report and preview first (temporary names), the garment last: a failure leaves no garment.
    let report_path = dir.join(format!("{name}.fit.json"));
    let preview_path = dir.join(format!("{name}.fit.png"));
    drape_stages::sim::dataset::write_json_atomic(&report_path, &fitted.report)?;
    fitted.preview(model).write_png(&preview_path)?;
    let path = file::write(dir, &r.garment, &fitted.topology, None, &[], uv.as_ref())?;
    if !ctx.quiet {
        print_fit(&fitted.report);
        println!(
            "wrote {} (and its mask), {} and {}",
            path.display(),
            report_path.display(),
            preview_path.display()
        );
    }
    Ok(fitted.report)
}

fn print_fit(r: &FitReport) {
    let given = |g: bool| if g { "given" } else { "detected" };
    println!(
        "units {} ({}), up {} ({}), front was {} in the file (next-best facing {:.1} mm worse), scale {:.3}{}",
        r.units,
        given(r.units_given),
        r.up,
        given(r.up_given),
        r.front_in_file,
        r.facing_margin_mm,
        r.scale,
        match (r.avatar_height_m, r.scale_allowed) {
            (Some(h), _) => format!(" (from the avatar's height, {h:.3} m)"),
            (None, true) => " (fitted)".to_string(),
            (None, false) => " (not fitted: --allow-scale or --avatar-height)".to_string(),
        }
    );
    let deg = |d: Option<f32>| d.map_or("none".to_string(), |d| format!("{d:.0}°"));
    println!(
        "pose: {} (sleeves {} / {} below horizontal; body's upper arms {:.0}° / {:.0}°)",
        r.pose,
        deg(r.sleeve_deg[0]),
        deg(r.sleeve_deg[1]),
        r.arm_deg[0],
        r.arm_deg[1]
    );
    println!(
        "gap to the body: before the fit mean {:.1} mm, max {:.1} mm, {:.1}% inside; after mean {:.1} mm, max {:.1} mm, {:.1}% inside ({} steps)",
        r.gap_before.mean_mm,
        r.gap_before.max_mm,
        r.gap_before.inside_percent,
        r.gap_after.mean_mm,
        r.gap_after.max_mm,
        r.gap_after.inside_percent,
        r.sim_steps
    );
    println!(
        "registered on the {} topology: error mean {:.2} mm, max {:.2} mm, {:.1}% of its vertices within 20 mm; {:.1} s",
        r.topology, r.registration_mean_mm, r.registration_max_mm, r.registration_covered_percent, r.seconds.total
    );
}

fn make(a: MakeArgs, ctx: &Ctx) -> anyhow::Result<()> {
    let model = load_body(a.body.as_deref())?;
    let kinds: Vec<GarmentKind> = if a.kind == "all" {
        template::KINDS.to_vec()
    } else {
        vec![GarmentKind::parse(&a.kind).with_context(|| {
            format!(
                "unknown garment kind `{}` (t-shirt, long-sleeve, shorts, trousers, skirt, dress, all)",
                a.kind
            )
        })?]
    };
    let body = Topology::body(&model);
    let mut skirt = None;
    // The atlases, for each garment's texturing layout (written into the OBJ as `vt`).
    let assets = drape_stages::garment::BodyAssets::new(model.clone());
    for kind in kinds {
        let topo = match kind.topology() {
            TopologyKind::Body => &body,
            TopologyKind::Skirt => skirt.get_or_insert(garment::skirt::skirt_topology(&model)?),
        };
        let mut p = GarmentParams::for_fit(kind, a.fit);
        p.sleeve = a.sleeve.unwrap_or(p.sleeve);
        p.hem = a.hem.unwrap_or(p.hem);
        p.waist = a.waist.unwrap_or(p.waist);
        p.neckline = a.neckline.unwrap_or(p.neckline);
        p.looseness = a.looseness.unwrap_or(p.looseness);
        let g = template::make(&model, topo, kind, &p, &a.betas)?;
        let path = file::write(&a.out, &g, topo, Some(&p), &a.betas, assets.garment_uv(&g).as_ref())?;
        if !ctx.quiet {
            println!(
                "wrote {} ({} vertices, {} faces, {} topology, {} fit)",
                path.display(),
                g.num_vertices(),
                g.faces.len(),
                topo.kind.name(),
                a.fit.name()
            );
            let r = fit_report(&model, topo, &g)?;
            let gaps: Vec<String> = ease::PLACES
                .iter()
                .zip(r.gap)
                .filter_map(|(place, gap)| gap.map(|g| format!("{place} {:.1}", g * 100.0)))
                .collect();
            println!(
                "  gap from the body (cm): {}; edges {:.1} / {:.1} / {:.1} mm (shortest / median / longest)",
                gaps.join(", "),
                r.edge_min * 1e3,
                r.edge_median * 1e3,
                r.edge_max * 1e3
            );
        }
    }
    Ok(())
}

fn parse_fit(s: &str) -> Result<Fit, String> {
    Fit::parse(s).ok_or_else(|| format!("unknown fit `{s}` (skin, fitted, regular, loose)"))
}

/// How `g` stands off the body and how its triangles came out (in canonical space).
fn fit_report(model: &BodyModel, topo: &Topology, g: &Garment) -> anyhow::Result<ease::FitReport> {
    let l = garment::parts::Landmarks::new(model, &model.joints(&[]))?;
    Ok(ease::measure_garment(&l, topo, g))
}

fn register_cmd(a: RegisterArgs, ctx: &Ctx) -> anyhow::Result<()> {
    let model = load_body(a.body.as_deref())?;
    let obj = mesh::read_obj_mesh(&a.obj)?;
    let (verts, faces) = (&obj.vertices, &obj.faces);
    let name = a.name.clone().unwrap_or_else(|| {
        a.obj
            .file_stem()
            .map_or("garment".into(), |s| s.to_string_lossy().into_owned())
    });
    // Before any work: the name makes the file names, and the files must not replace the input.
    drape_stages::formats::names::check_file_name("garment name", &name)?;
    let target = a.out.join(format!("{name}.obj"));
    let same = |p: &std::path::Path| std::fs::canonicalize(p).ok();
    if target.exists() && same(&target) == same(&a.obj) {
        anyhow::bail!(
            "{}: registering it into {} would overwrite it with the registered mesh; give another --out or --name",
            a.obj.display(),
            a.out.display()
        );
    }
    let joints = model.joints(&[]);
    let l = garment::parts::Landmarks::new(&model, &joints)?;
    let crotch = garment::crotch_height(&model);
    let skirt_like = garment::is_skirt_like(verts, faces, crotch, l.ankle[0].y.max(l.ankle[1].y));
    let topo = if skirt_like {
        garment::skirt::skirt_topology(&model)?
    } else {
        Topology::body(&model)
    };
    let r = register::register(&name, verts, faces, &topo, &register::RegisterOptions::default())
        .with_context(|| format!("registering {}", a.obj.display()))?;
    // The mesh's own UVs, carried onto the registered surface (`drape run` keeps them from the OBJ).
    let uv = obj
        .uv
        .as_ref()
        .map(|u| drape_stages::body::uv::texture::transfer(verts, faces, u, &r.garment.rest, &r.garment.faces));
    let path = file::write(&a.out, &r.garment, &topo, None, &[], uv.as_ref())?;
    if !ctx.quiet {
        println!(
            "registered {} on the {} topology (the {} model): {} vertices; error mean {:.2} mm, max {:.2} mm; {:.1}% of its vertices within 20 mm",
            a.obj.display(),
            topo.kind.name(),
            if skirt_like { "skirt" } else { "non-skirt" },
            r.garment.num_vertices(),
            r.error_mean * 1e3,
            r.error_max * 1e3,
            r.covered * 100.0
        );
        println!("wrote {}", path.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::parse_height;

    #[test]
    fn heights_read_in_each_unit_and_bare_metres_only_where_plausible() {
        for (s, m) in [
            ("1.86", 1.86),
            ("1.86m", 1.86),
            ("186cm", 1.86),
            ("186 cm", 1.86),
            ("1860mm", 1.86),
        ] {
            let got = parse_height(s).unwrap_or_else(|e| panic!("{s}: {e}"));
            assert!((got - m).abs() < 1e-5, "{s}: {got}");
        }
        // The bounds are inclusive: 0.5 m and 3 m are heights, just beyond them are not.
        assert_eq!(parse_height("0.5").unwrap(), 0.5);
        assert_eq!(parse_height("300cm").unwrap(), 3.0);
        for s in ["0.49", "3.01m", "186", "-1.8", "NaNm", "infcm"] {
            assert!(parse_height(s).is_err(), "{s} read as a height");
        }
        assert!(parse_height("186").unwrap_err().contains("give its unit (e.g. 186cm)"));
        assert!(parse_height("6ft").unwrap_err().contains("unknown unit `ft`"));
        assert!(parse_height("tall").unwrap_err().contains("unknown unit `tall`"));
        assert!(parse_height("1.8.6m").unwrap_err().contains("is not a height"));
    }
}
