//! Model mode through the staged graph equals the monolithic sampling path: the conditions built by the
//! body crate's own frame encoder, `Pyramid::sample` with the same seed, the UV image read back and
//! skinned. Holds the wiring (per-level stages, fixed per-sequence latents, ordering, `--levels`).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use drape_body::default_body::default_body;
use drape_body::unpose::GarmentFrame;
use drape_body::uv::encode::encode_frame;
use drape_body::uv::{RasterPlan, reconstruct, resample};
use drape_formats::cache::read_pc2;
use drape_formats::motion::read_motion;
use drape_model::burn::prelude::Device;
use drape_model::{BackendKind, Conditions, PyramidConfig, SampleOptions, checkpoint};
use drape_stages::drape::{self, GraphOptions};
use drape_stages::garment::{BodyAssets, GarmentSpec};
use drape_stages::pyramids::{ModelSet, channel_first, channel_last, tensor};
use drape_stages::sequence::{FrameRange, RunOptions, SequenceSpec};
use glam::Vec3;

const SEED: u64 = 7;

fn walk() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../samples/motions/humanoid3d_walk.txt")
}

/// The drape of `frames` by the monolithic path, stopping after `stop` levels.
fn reference(
    config: &PyramidConfig,
    dir: &Path,
    frames: std::ops::Range<usize>,
    stop: Option<usize>,
) -> Vec<Vec<Vec3>> {
    let device = Device::flex();
    let pyramid = checkpoint::load_pyramid(dir, config, &device).unwrap();
    let model = default_body().unwrap();
    let assets = BodyAssets::new(model.clone());
    let lg = assets.garment(&GarmentSpec::parse("t-shirt").unwrap()).unwrap();
    let (g, ta) = (&lg.garment, &lg.topology);
    let atlas = ta.atlas(&model).unwrap();
    let motion = read_motion(&walk()).unwrap();
    let [h, w] = config.atlas;
    let binding = ta.topology.binding.subset(&g.vertices);
    drape_body::retarget::retarget(&model, &[], &motion, frames)
        .unwrap()
        .iter()
        .map(|pose| {
            let enc = encode_frame(&model, &ta.topology, atlas, g, &[], pose, None);
            let img = |name: &str| {
                let full = &enc.images.iter().find(|(n, _)| *n == name).unwrap().1;
                resample::downscale(full, h, w)
            };
            let (t, b) = (img("garment_template"), img("body_posed"));
            let conds = Conditions::new(
                config,
                tensor(&channel_first(&t), [1, 3, h, w], &device),
                tensor(&channel_first(&b), [1, 3, h, w], &device),
                tensor(&t.mask, [1, 1, h, w], &device),
            );
            let mut opts = SampleOptions::seed(SEED);
            if let Some(s) = stop {
                opts = opts.stop_after(s - 1);
            }
            let uv = pyramid.sample(&conds, opts).unwrap().uv;
            let values = uv.into_data().try_to_vec::<f32>().unwrap();
            let flat = reconstruct::bilinear(
                &RasterPlan::new(atlas, g, h, w),
                &channel_last(&values, &t.mask, h, w, 3),
            );
            let canonical: Vec<Vec3> = (0..g.num_vertices())
                .map(|i| {
                    let p = Vec3::new(flat[i * 3], flat[i * 3 + 1], flat[i * 3 + 2]);
                    if p.is_finite() { p } else { g.rest[i] }
                })
                .collect();
            GarmentFrame::new(&model, &binding, &[], pose).skin(&canonical)
        })
        .collect()
}

fn staged(dir: &Path, out: &Path, frames: &str, levels: Option<usize>) -> Vec<Vec<[f32; 3]>> {
    let set = ModelSet::open(dir, BackendKind::Flex).unwrap();
    let opts = RunOptions {
        assets: Arc::new(BodyAssets::new(default_body().unwrap())),
        betas: vec![],
        model: Some(Arc::new(set)),
        levels,
        with_body: false,
        clean_temporaries: true,
    };
    let spec = SequenceSpec {
        name: "walk".into(),
        motion: walk(),
        garment: GarmentSpec::parse("t-shirt").unwrap(),
        frames: FrameRange::parse(frames).unwrap(),
        seed: SEED,
        outputs: vec![drape_stages::output::Output::new(out).unwrap()],
        rate: None,
    };
    let g = GraphOptions {
        push_out: None,
        ..GraphOptions::default()
    };
    let run = drape::build(vec![spec], opts, &g, None).unwrap();
    let report = run.graph.run().unwrap();
    assert!(run.log.lock().unwrap().failed.is_empty());
    // Every level is a stage of its own.
    for s in ["encode", "level0", "level1", "level2", "skin"] {
        assert!(report.stages.iter().any(|r| r.name == s), "no stage {s}: {report}");
    }
    read_pc2(out).unwrap().frames
}

#[test]
fn the_staged_graph_equals_the_monolithic_sampling_path() {
    let dir = tempfile::tempdir().unwrap();
    let config = PyramidConfig::small();
    let device = Device::flex();
    checkpoint::save_pyramid(&config.init(&device), &config, &dir.path().join("ckpt")).unwrap();
    let ckpt = dir.path().join("ckpt");
    for (levels, frames) in [(None, 3..6), (Some(1), 0..2)] {
        let got = staged(
            &ckpt,
            &dir.path().join("g.pc2"),
            &format!("{}..{}", frames.start, frames.end),
            levels,
        );
        let want = reference(&config, &ckpt, frames, levels);
        assert_eq!(got.len(), want.len());
        let mut worst = 0f32;
        for (a, b) in got.iter().zip(&want) {
            assert_eq!(a.len(), b.len());
            for (p, q) in a.iter().zip(b) {
                worst = worst.max((Vec3::from(*p) - *q).length());
            }
        }
        assert!(
            worst < 1e-4,
            "levels {levels:?}: staged and monolithic differ by {worst} m"
        );
    }
}
