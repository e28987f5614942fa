//! The UV representation's error floor: the training set's own target images (what a perfect
//! network would output) read back at the vertices and skinned exactly as `drape run`'s reconstruct
//! stage does, V2V (mm, mean over vertices and frames) against the simulation. At atlas resolution,
//! and box-downscaled to a coarser level's resolution then push-pull filled and resized back (the
//! sampling path of a pyramid whose last level runs there); beside the skinned template (zero
//! offsets), which should equal `drape eval --baseline`'s V2V on the same split.
//!
//! `cargo run --release -p drape-stages --example uv_floor -- TRAINING_SET [GARMENT,...] [val|train]`

use std::path::Path;

use drape_model::burn::prelude::*;
use drape_model::pyramid::downscale_mean;
use drape_model::upscaler::{push_pull_fill, resize_to};
use drape_stages::body::retarget::Retargeter;
use drape_stages::body::unpose::GarmentFrame;
use drape_stages::body::uv::RasterPlan;
use drape_stages::body::uv::reconstruct;
use drape_stages::formats::cache::pc2::read_pc2;
use drape_stages::formats::motion::read_motion;
use drape_stages::garment::{BodyAssets, GarmentSpec};
use drape_stages::pyramids::channel_last;
use drape_stages::sim::dataset::{self, DatasetIndex};
use drape_stages::training_set::{Split, TrainingSet, source_body};
use glam::Vec3;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let data = Path::new(&args[1]);
    let garments: Vec<String> = args
        .get(2)
        .map(|s| s.split(',').map(String::from).collect())
        .unwrap_or_default();
    let split = if args.get(3).is_some_and(|s| s == "train") {
        Split::Train
    } else {
        Split::Val
    };
    let set = TrainingSet::open_subset(data, split, &[], &garments).unwrap();
    let index = &set.index;
    let src: DatasetIndex = dataset::read_json(&index.source.join(dataset::INDEX_FILE)).unwrap();
    let assets = BodyAssets::new(source_body(&src).unwrap());
    let [h, w] = index.atlas;
    let dev = Device::flex();
    // Resolutions: the atlas, then halvings down to level 0 of the small config (64×32 at 256×128).
    let sizes: Vec<[usize; 2]> = (0..3).map(|k| [h >> k, w >> k]).collect();
    println!(
        "| garment | frames | template | {} |",
        sizes
            .iter()
            .map(|[h, w]| format!("{h}×{w}"))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    println!("|---|---|---|{}", "---|".repeat(sizes.len()));
    let mut frame_no = 0usize;
    let mut per_garment: Vec<(String, usize, Vec<f64>)> = Vec::new();
    for item in index.items.iter().filter(|i| i.split == split) {
        let rec = src.items.iter().find(|r| r.id == item.id).unwrap();
        let g = &index.garments[item.garment];
        let loaded = assets.garment(&GarmentSpec::Obj(g.template.clone())).unwrap();
        let garment = &loaded.garment;
        let atlas = loaded.topology.atlas(&assets.model).unwrap();
        let plan = RasterPlan::new(atlas, garment, h, w);
        let binding = loaded.topology.topology.binding.subset(&garment.vertices);
        let m = read_motion(Path::new(&rec.key.motion)).unwrap();
        let retarget = Retargeter::new(&assets.model, &[], &m).unwrap();
        let sim = read_pc2(&index.source.join(&rec.output)).unwrap();
        let mut sums = vec![0.0f64; sizes.len() + 1];
        for (k, posed) in sim.frames.iter().enumerate() {
            let b = set.batch(&[frame_no]);
            frame_no += 1;
            let pose = retarget.pose(&m, rec.first_frame + k);
            let frame = GarmentFrame::new(&assets.model, &binding, &[], &pose);
            let v2v = |offsets: Option<&[f32]>| -> f64 {
                let canonical: Vec<Vec3> = (0..garment.rest.len())
                    .map(|i| {
                        let p = offsets.map_or(Vec3::ZERO, |o| Vec3::new(o[i * 3], o[i * 3 + 1], o[i * 3 + 2]));
                        garment.rest[i] + if p.is_finite() { p } else { Vec3::ZERO }
                    })
                    .collect();
                let world = frame.skin(&canonical);
                world
                    .iter()
                    .zip(posed)
                    .map(|(a, s)| a.distance(Vec3::from_array(*s)) as f64)
                    .sum::<f64>()
                    / world.len() as f64
            };
            sums[0] += v2v(None);
            let target = Tensor::<4>::from_data(TensorData::new(b.target.clone(), [1, 3, h, w]), &dev);
            let mask = Tensor::<4>::from_data(TensorData::new(b.mask.clone(), [1, 1, h, w]), &dev);
            for (s, size) in sizes.iter().enumerate() {
                // The level's image as training makes it (box mean, masked by the level's mask),
                // filled and brought back to the atlas as the sampling path does.
                let lmask = drape_model::pyramid::downscale_mask(mask.clone(), *size);
                let level = downscale_mean(target.clone(), *size) * lmask.clone();
                let up = resize_to(push_pull_fill(level, lmask), [h, w]) * mask.clone(); // [1, 3, H, W]
                let values = up.into_data().try_to_vec::<f32>().unwrap();
                let img = channel_last(&values, &b.mask, h, w, 3);
                let flat = reconstruct::bilinear(&plan, &img);
                sums[s + 1] += v2v(Some(&flat));
            }
        }
        let n = sim.frames.len();
        match per_garment.iter_mut().find(|(name, ..)| *name == g.name) {
            Some((_, frames, acc)) => {
                *frames += n;
                acc.iter_mut().zip(&sums).for_each(|(a, s)| *a += s);
            }
            None => per_garment.push((g.name.clone(), n, sums.clone())),
        }
    }
    for (name, frames, sums) in per_garment {
        let cells: Vec<String> = sums
            .iter()
            .map(|s| format!("{:.2}", s / frames as f64 * 1000.0))
            .collect();
        println!("| {name} | {frames} | {} |", cells.join(" | "));
    }
}
