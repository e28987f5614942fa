//! Simulated frames per second on the default body: t-shirt and dress on walk and spin (30 fps clips).
//! `cargo bench -p drape-sim --bench frames` (set `DRAPE_BENCH_FRAMES` to change the frame count).
//! The settle before the first frame is timed separately: the rate is that of the motion frames.
//! `DRAPE_BENCH_GARMENTS=t-shirt,long-sleeve,trousers,dress` and `DRAPE_BENCH_CLIPS=walk,spin` pick rows;
//! (`KIND:FIT` picks a fit: `trousers:skin` is the template before ease); `DRAPE_BENCH_WORST=1` names
//! the edge that strains most in each clip, beside the strain the skinned body forces on it;
//! `DRAPE_BENCH_THREADS` sets the solver threads (default: all cores); `DRAPE_BENCH_SIM` (JSON) overrides
//! solver settings.
//! The two `glued` columns are a reference, not the simulator: the template glued to the skinned body
//! (`GarmentSim::glued`), its strain and share inside the body. They are what the body's own deformation
//! (linear blend skinning stretches the skin at hips and shoulders, and lets limbs intersect in tucks)
//! forces on a garment that cannot slide.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use drape_body::default_body::default_body;
use drape_body::garment::{Fit, GarmentKind, GarmentParams, Topology, TopologyKind, skirt::skirt_topology, template};
use drape_body::retarget::Retargeter;
use drape_formats::motion::read_motion;
use drape_sim::{Fabric, GarmentSim, SequenceConfig, SequenceQuality, metrics};

fn main() {
    let frames: usize = std::env::var("DRAPE_BENCH_FRAMES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(30);
    // Solver threads: all cores by default (`DRAPE_BENCH_THREADS=1` for the single-threaded figure).
    let threads: usize = std::env::var("DRAPE_BENCH_THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    eprintln!("solver threads: {threads}");
    let model = Arc::new(default_body().unwrap());
    println!(
        "| garment | vertices | clip | frames | settle s | frames/s | substeps/frame | inside % | strain mean % | strain max % | glued strain % | glued inside % |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let list = |var: &str, default: &str| -> Vec<String> {
        std::env::var(var)
            .unwrap_or_else(|_| default.into())
            .split(',')
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
            .collect()
    };
    // `KIND` or `KIND:FIT` (skin, fitted, regular: the default, loose).
    let kinds: Vec<(GarmentKind, Fit)> = list("DRAPE_BENCH_GARMENTS", "t-shirt,long-sleeve,dress")
        .iter()
        .map(|s| {
            let (k, f) = s.split_once(':').unwrap_or((s, "regular"));
            let kind = GarmentKind::parse(k).unwrap_or_else(|| panic!("unknown garment `{s}`"));
            (kind, Fit::parse(f).unwrap_or_else(|| panic!("unknown fit `{f}`")))
        })
        .collect();
    let clips = list("DRAPE_BENCH_CLIPS", "walk,spin");
    let mut config = SequenceConfig::default();
    // Solver settings to compare (defaults otherwise): `DRAPE_BENCH_SIM='{"max_body_motion": 0.008}'`
    // overrides the named `SimConfig` fields.
    if let Ok(json) = std::env::var("DRAPE_BENCH_SIM") {
        let mut value = serde_json::to_value(&config.sim).unwrap();
        let over: serde_json::Value = serde_json::from_str(&json).expect("DRAPE_BENCH_SIM: a JSON object");
        for (k, v) in over.as_object().expect("DRAPE_BENCH_SIM: a JSON object") {
            assert!(value.get(k).is_some(), "DRAPE_BENCH_SIM: SimConfig has no field `{k}`");
            value[k] = v.clone();
        }
        config.sim = serde_json::from_value(value).expect("DRAPE_BENCH_SIM: field types");
        eprintln!("solver settings: {}", serde_json::to_string(&config.sim).unwrap());
    }
    for (kind, fit) in kinds {
        let topo = match kind.topology() {
            TopologyKind::Body => Topology::body(&model),
            TopologyKind::Skirt => skirt_topology(&model).unwrap(),
        };
        let g = template::make(&model, &topo, kind, &GarmentParams::for_fit(kind, fit), &[]).unwrap();
        let name = format!("{}:{}", kind.name(), fit.name());
        for clip in &clips {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../samples/motions/humanoid3d_{clip}.txt"));
            let motion = read_motion(&path).unwrap();
            let r = Retargeter::new(&model, &[], &motion).unwrap();
            let mut sim = GarmentSim::new(
                model.clone(),
                &topo,
                &g,
                &[],
                &Fabric::cotton(),
                motion.fps,
                config.clone(),
            )
            .unwrap();
            sim.set_threads(threads).unwrap();
            let t0 = Instant::now();
            sim.advance(&r.pose(&motion, 0)).unwrap();
            let settle = t0.elapsed().as_secs_f64();
            let mut q = SequenceQuality::default();
            // `DRAPE_BENCH_WORST=1`: name the edge that strains most (rest length, where, when).
            let worst_edges = std::env::var_os("DRAPE_BENCH_WORST").is_some();
            let mut glued_max = 0.0f32;
            let mut worst = (0.0f32, 0.0f32, glam::Vec3::ZERO, 0usize, 0u32, 0u32);
            // Reference: the share of the template glued to the skin (`GarmentSim::glued`) inside the body.
            let mut glued_inside = 0.0f64;
            let (mut phases, mut queries) = ([0.0f32; 5], 0u64);
            // Only posing and stepping are timed (not the glued template's inside share).
            let mut total = 0.0f64;
            let frames = frames.min(motion.frames() - 1);
            for f in 1..=frames {
                let t1 = Instant::now();
                let pose = r.pose(&motion, f);
                let out = sim.advance(&pose).unwrap();
                total += t1.elapsed().as_secs_f64();
                let body = sim.collider().frame(out.body.clone()).unwrap();
                let glued = metrics::quality(&sim.glued(&pose), &[], sim.collider(), &body, config.quality_depth);
                glued_inside += glued.inside_percent as f64 / frames as f64;
                q.add(&out.quality, out.stats.substeps);
                if worst_edges {
                    let glued_points = sim.glued(&pose);
                    let (_, gmax) = metrics::edge_strain(&glued_points, sim.links());
                    glued_max = glued_max.max(gmax);
                    for l in sim.links() {
                        let st =
                            (out.garment[l.a as usize].distance(out.garment[l.b as usize]) - l.rest).abs() / l.rest;
                        if st > worst.0 {
                            worst = (st, l.rest, g.rest[l.a as usize], f, l.a, l.b);
                        }
                    }
                }
                queries += out.stats.queries;
                for (a, b) in phases.iter_mut().zip(out.stats.seconds) {
                    *a += b;
                }
            }
            let fps = frames as f64 / total;
            if worst_edges {
                eprintln!(
                    "{name} {clip}: worst edge {:.0} % (glued to the skin: {:.0} %) at frame {}, rest {:.1} mm at {:.3} (vertices {} {})",
                    worst.0 * 100.0,
                    glued_max * 100.0,
                    worst.3,
                    worst.1 * 1e3,
                    worst.2,
                    worst.4,
                    worst.5
                );
            }
            let share = phases.map(|s| 100.0 * s as f64 / total);
            eprintln!(
                "{name} {clip}: hash {:.0}%, integrate {:.0}%, bending {:.0}%, stretch {:.0}%, collision {:.0}% \
                 ({:.0} queries/frame), rest {:.0}%",
                share[0],
                share[1],
                share[2],
                share[3],
                share[4],
                queries as f64 / frames as f64,
                100.0 - share.iter().sum::<f64>()
            );
            println!(
                "| {name} | {} | {clip} | {frames} | {settle:.2} | {fps:.1} | {:.1} | {:.3} | {:.2} | {:.1} | {:.2} | {:.3} |",
                g.num_vertices(),
                q.mean_substeps,
                q.mean_inside_percent,
                q.mean_strain * 100.0,
                q.max_strain * 100.0,
                q.mean_glued_strain * 100.0,
                glued_inside
            );
        }
    }
}
