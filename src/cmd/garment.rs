//! `drape garment`: make built-in garment templates, register a garment OBJ.

use std::path::PathBuf;

use anyhow::Context as _;
use drape_stages::body::BodyModel;
use drape_stages::body::default_body::load_body;
use drape_stages::body::garment::{
    self, Fit, Garment, GarmentKind, GarmentParams, Topology, TopologyKind, ease, file, mesh, register, template,
};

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
    }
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
