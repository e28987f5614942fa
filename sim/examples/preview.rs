//! Contact sheet of a simulated sequence: body (grey) and garment (colour), front and side rows.
//! `cargo run --release -p drape-sim --example preview -- MOTION GARMENT FABRIC OUT.png [COUNT] [N | A..B]`
use std::path::Path;
use std::sync::Arc;

use drape_body::default_body::default_body;
use drape_body::garment::{Topology, TopologyKind, file, skirt::skirt_topology};
use drape_formats::motion::read_motion;
use drape_formats::preview::{Camera, ContactSheet, Image, render_mesh};
use drape_sim::{Fabric, MotionFrames, SequenceConfig};
use glam::{Vec2, Vec3};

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
    let count: usize = a.get(5).map_or(6, |s| s.parse().unwrap());
    // FRAMES: `N` (the first N) or `A..B`.
    let range = match a.get(6).map(|s| s.split_once("..")) {
        None => 0..motion.frames(),
        Some(None) => 0..a[6].parse::<usize>().unwrap().min(motion.frames()),
        Some(Some((lo, hi))) => lo.parse().unwrap()..hi.parse::<usize>().unwrap().min(motion.frames()),
    };
    let n = range.len();
    let picks: Vec<usize> = (0..count).map(|i| i * (n - 1) / (count - 1).max(1)).collect();
    let mut frames = MotionFrames::new(
        model.clone(),
        &topo,
        &g,
        &[],
        &fabric,
        &motion,
        range,
        SequenceConfig::default(),
    )
    .unwrap();
    frames
        .set_threads(std::thread::available_parallelism().map_or(1, |n| n.get()))
        .unwrap();
    let tile = 320;
    let mut sheet = ContactSheet::new(tile, tile, picks.len());
    let mut rows: [Vec<Image>; 2] = [vec![], vec![]];
    let mut fwd0 = None;
    for f in frames {
        let f = f.unwrap();
        if !picks.contains(&f.index) {
            continue;
        }
        eprintln!(
            "frame {} inside {:.2}% strain {:.4}/{:.3}",
            f.index, f.quality.inside_percent, f.quality.mean_strain, f.quality.max_strain
        );
        let centre = f.garment.iter().copied().sum::<Vec3>() / f.garment.len() as f32;
        let fwd = *fwd0.get_or_insert(Vec3::X);
        let left = Vec3::Y.cross(fwd);
        for (row, look) in [-fwd, -left].into_iter().enumerate() {
            let cam = Camera {
                centre,
                forward: look,
                up: Vec3::Y,
                pixels_per_metre: tile as f32 / 1.4,
            };
            let mut img = Image::new(tile, tile, [235, 235, 230]);
            let y0 = cam.project(Vec3::new(centre.x, 0.0, centre.z), tile, tile).y;
            img.line(Vec2::new(0.0, y0), Vec2::new(tile as f32, y0), [120, 120, 120]);
            render_mesh(&mut img, &cam, &f.body, &model.faces, [0.7, 0.7, 0.7]);
            render_mesh(&mut img, &cam, &f.garment, &g.faces, [0.85, 0.35, 0.3]);
            rows[row].push(img);
        }
    }
    for img in rows.into_iter().flatten() {
        sheet.push(img).unwrap();
    }
    sheet.write_png(Path::new(&a[4])).unwrap();
}
