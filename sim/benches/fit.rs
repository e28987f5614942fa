//! Time of `drape garment fit` on the default body: built-in garments moved into the transform
//! (centimetres, Z up, facing −Z, tops in a T-pose, 6 % larger) and fitted back with the scale allowed,
//! with the mean distance (both ways) to the garment made directly on the body and the vertices left
//! inside it. `cargo bench -p drape-sim --bench fit`; `DRAPE_BENCH_GARMENTS=dress,long-sleeve` picks
//! rows, `DRAPE_BENCH_THREADS` the solver threads (default: all cores), `DRAPE_BENCH_SIZE` the avatar's
//! size (default 1.06), `DRAPE_BENCH_SCALE=given` gives the fit the avatar's height instead of fitting
//! the size.

use std::time::Instant;

use drape_body::default_body::default_body;
use drape_body::garment::foreign::surface::BodySurface;
use drape_body::garment::foreign::{self, PoseChoice};
use drape_body::garment::parts::Landmarks;
use drape_body::garment::register::TriangleGrid;
use drape_body::garment::{GarmentKind, GarmentParams, Topology, TopologyKind, skirt, template};
use drape_body::skin::BodyPose;
use drape_body::unpose::GarmentFrame;
use drape_sim::fit::{FitOptions, fit};
use glam::{Quat, Vec3};

fn one_way(a: &[Vec3], b: &[Vec3], bf: &[[u32; 3]]) -> f32 {
    let grid = TriangleGrid::new(b, bf, 0.1);
    a.iter()
        .map(|p| grid.closest(*p, 0.1).map_or(0.1, |h| h.2))
        .sum::<f32>()
        / a.len() as f32
}

fn main() {
    let threads: usize = std::env::var("DRAPE_BENCH_THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let kinds: Vec<GarmentKind> = std::env::var("DRAPE_BENCH_GARMENTS")
        .unwrap_or_else(|_| "dress,long-sleeve,t-shirt,trousers".into())
        .split(',')
        .map(|s| GarmentKind::parse(s.trim()).unwrap_or_else(|| panic!("unknown garment `{s}`")))
        .collect();
    // How much larger the avatar the garments are made for is (the 6 %); `DRAPE_BENCH_SIZE`.
    let size: f32 = std::env::var("DRAPE_BENCH_SIZE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1.06);
    // `DRAPE_BENCH_SCALE=given`: the avatar's height given (`avatar_height`) instead of the size fitted.
    let given = std::env::var("DRAPE_BENCH_SCALE").is_ok_and(|s| s == "given");
    let model = default_body().unwrap();
    let l = Landmarks::new(&model, &model.joints(&[])).unwrap();
    let mut t_pose = BodyPose::rest(model.num_joints());
    for (s, name) in [(0, "LeftArm"), (1, "RightArm")] {
        let d = l.elbow[s] - l.shoulder[s];
        let below = (-d.y).atan2(d.x.abs());
        t_pose.rotations[model.joint(name).unwrap()] = Quat::from_rotation_z(if d.x > 0.0 { below } else { -below });
    }
    eprintln!("solver threads: {threads}");
    println!(
        "| garment | vertices | fit s | place s | simulate s | steps | scale | pose | distance to the original mm | inside |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let dir = std::env::temp_dir().join(format!("drape-fit-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for kind in kinds {
        let topo = match kind.topology() {
            TopologyKind::Body => Topology::body(&model),
            TopologyKind::Skirt => skirt::skirt_topology(&model).unwrap(),
        };
        let g = template::make(&model, &topo, kind, &GarmentParams::default_for(kind), &[]).unwrap();
        let pose = if kind.is_top() {
            t_pose.clone()
        } else {
            BodyPose::rest(model.num_joints())
        };
        let posed = GarmentFrame::new(&model, &topo.binding.subset(&g.vertices), &[], &pose).skin(&g.rest);
        let moved: Vec<Vec3> = posed
            .iter()
            .map(|&p| {
                let p = Quat::from_rotation_y(std::f32::consts::PI) * p * size;
                Vec3::new(p.x, -p.z, p.y) * 100.0
            })
            .collect();
        let path = dir.join(format!("{}.obj", kind.name()));
        drape_body::obj::write_obj(&path, &moved, &g.faces, "bench").unwrap();
        let mesh = foreign::read::read(&path).unwrap();
        let opts = FitOptions {
            allow_scale: !given,
            avatar_height: given.then(|| drape_sim::fit::body_height(&model) * size),
            pose: PoseChoice::Auto,
            threads,
            ..FitOptions::default()
        };
        let t = Instant::now();
        let out = fit(&model, &mesh, kind.name(), &opts, &mut |_| {}).unwrap();
        let secs = t.elapsed().as_secs_f32();
        let r = &out.registration.garment;
        let d = 0.5 * (one_way(&r.rest, &g.rest, &g.faces) + one_way(&g.rest, &r.rest, &r.faces));
        let body = BodySurface::new(&model.template, &model.faces, 0.05);
        let inside = r
            .rest
            .iter()
            .filter(|p| body.closest(**p).is_some_and(|h| h.distance < 0.0))
            .count();
        let rep = &out.report;
        println!(
            "| {} | {} | {secs:.1} | {:.1} | {:.1} | {} | {:.3} (true {:.3}) | {} | {:.2} | {inside} |",
            kind.name(),
            g.num_vertices(),
            rep.seconds.place,
            rep.seconds.simulate,
            rep.sim_steps,
            rep.scale,
            1.0 / size,
            rep.pose,
            d * 1e3
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
