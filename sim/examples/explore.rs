//! Quick look at a sequence: `cargo run --release -p drape-sim --example explore -- MOTION GARMENT FABRIC [FRAMES]`.
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use drape_body::default_body::default_body;
use drape_body::garment::{Topology, TopologyKind, file, skirt::skirt_topology};
use drape_formats::motion::read_motion;
use drape_sim::{Fabric, MotionFrames, SequenceConfig, SequenceQuality};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let model = Arc::new(default_body().unwrap());
    let motion = read_motion(Path::new(&a[1])).unwrap();
    let gpath = format!("samples/garments/{}.obj", a[2]);
    let mask = file::read_mask(Path::new(&gpath)).unwrap();
    let topo = match mask.topology {
        TopologyKind::Body => Topology::body(&model),
        TopologyKind::Skirt => skirt_topology(&model).unwrap(),
    };
    let g = file::read(Path::new(&gpath), &topo).unwrap();
    let fabric = Fabric::by_name(&a[3]).unwrap();
    let n: usize = a
        .get(4)
        .map_or(motion.frames(), |s| s.parse().unwrap())
        .min(motion.frames());
    let t0 = Instant::now();
    let frames = MotionFrames::new(model, &topo, &g, &[], &fabric, &motion, 0..n, {
        let mut c = SequenceConfig::default();
        if let Ok(v) = std::env::var("ITER") {
            c.sim.iterations = v.parse().unwrap();
        }
        if let Ok(v) = std::env::var("BLEND") {
            c.blend_seconds = v.parse().unwrap();
        }
        if let Ok(v) = std::env::var("HOLD") {
            c.hold_seconds = v.parse().unwrap();
        }
        if let Ok(v) = std::env::var("SF") {
            c.settle_friction = v.parse().unwrap();
        }
        if let Ok(v) = std::env::var("BITER") {
            c.sim.bending_iterations = v.parse().unwrap();
        }
        if let Ok(v) = std::env::var("MINSUB") {
            c.sim.min_substeps = v.parse().unwrap();
        }
        if let Ok(v) = std::env::var("MOTION") {
            c.sim.max_body_motion = v.parse().unwrap();
        }
        c
    })
    .unwrap();
    eprintln!(
        "{} vertices, {} carried, {} frames at {} fps",
        g.num_vertices(),
        frames.sim().carried().len(),
        n,
        motion.fps
    );
    let links = frames.sim().links().to_vec();
    let mut q = SequenceQuality::default();
    let mut t1 = None;
    for f in frames {
        let f = f.unwrap();
        if t1.is_none() {
            t1 = Some(Instant::now());
            eprintln!("settle {:.2}s", t0.elapsed().as_secs_f32());
        }
        q.add(&f.quality, f.stats.substeps);
        if f.index == 0 || f.index == 20 {
            let mut e: Vec<(f32, usize)> = links
                .iter()
                .enumerate()
                .map(|(k, l)| {
                    (
                        (f.garment[l.a as usize].distance(f.garment[l.b as usize]) - l.rest).abs() / l.rest,
                        k,
                    )
                })
                .collect();
            e.sort_by(|a, b| b.0.total_cmp(&a.0));
            let over = |t: f32| e.iter().filter(|x| x.0 > t).count();
            eprintln!(
                "edges over 10%: {}, 30%: {}, 100%: {} of {}",
                over(0.1),
                over(0.3),
                over(1.0),
                e.len()
            );
            for &(s, k) in &e[..5] {
                let l = links[k];
                eprintln!(
                    "  strain {s:.2} rest {:.4} at {:?} (template {:?}) topo v {}",
                    l.rest, f.garment[l.a as usize], g.rest[l.a as usize], g.vertices[l.a as usize]
                );
            }
        }
        if f.index % 10 == 0 {
            eprintln!(
                "frame {} inside {:.2}% strain {:.4}/{:.3} substeps {}",
                f.index, f.quality.inside_percent, f.quality.mean_strain, f.quality.max_strain, f.stats.substeps
            );
        }
    }
    let dt = t1.unwrap().elapsed().as_secs_f32();
    eprintln!("{:?}\n{:.1} frames/s after settle", q, (n - 1) as f32 / dt);
}
