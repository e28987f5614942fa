//! A stage of a Rust program's own in the drape graph (`RunConfig::insert_after`): it sees every
//! draped frame after skin and what it hands on is what the caches hold (here: the skinned garment
//! lifted by exactly 1 cm against the same run without it); a failing one stops the run naming the
//! stage and frame and leaves no cache; a stage can only go after a stage that exists.

use std::path::{Path, PathBuf};

use drape_formats::cache::read_pc2;
use drape_stages::config::{DrapeSettings, RunConfig};
use drape_stages::custom::{CustomStage, FrameStage};
use drape_stages::frame::DrapedFrame;
use drape_stages::garment::GarmentSpec;
use drape_stages::graph_file::GraphShape;
use drape_stages::output::Output;
use drape_stages::sequence::{FrameRange, SequenceSpec};

struct Lift;
impl FrameStage for Lift {
    fn apply(&mut self, mut f: DrapedFrame) -> Result<DrapedFrame, drape_stages::error::BoxError> {
        f.garment.iter_mut().for_each(|p| p[1] += 0.01);
        Ok(f)
    }
}

struct Fails;
impl FrameStage for Fails {
    fn apply(&mut self, f: DrapedFrame) -> Result<DrapedFrame, drape_stages::error::BoxError> {
        if f.motion_frame == 3 {
            return Err("the wind died".into());
        }
        Ok(f)
    }
}

fn config(out: &Path) -> RunConfig {
    RunConfig {
        sequences: vec![SequenceSpec {
            name: "walk_shorts".into(),
            motion: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../samples/motions/humanoid3d_walk.txt"),
            garment: GarmentSpec::parse("shorts").unwrap(),
            frames: FrameRange::parse("0..6").unwrap(),
            seed: 0,
            outputs: vec![Output::new(out).unwrap()],
            rate: None,
        }],
        drape: DrapeSettings {
            baseline: true,
            push_out: false,
            ..DrapeSettings::default()
        },
        device: "cpu".into(),
        thresholds: Default::default(),
        clean_temporaries: true,
        graph: GraphShape::default(),
    }
}

fn run(c: RunConfig) -> Result<(), String> {
    let p = c.prepare().map_err(|e| e.to_string())?;
    let r = drape_stages::drape::build(c.sequences, p.run, &p.graph, None).map_err(|e| e.to_string())?;
    r.graph.run().map(|_| ()).map_err(|e| e.to_string())
}

#[test]
fn a_custom_stage_changes_what_the_caches_hold_and_its_error_stops_the_run() {
    let d = tempfile::tempdir().unwrap();
    run(config(&d.path().join("plain.pc2"))).unwrap();
    let mut lifted = config(&d.path().join("lifted.pc2"));
    lifted
        .insert_after("skin", CustomStage::new("lift", 2, |_| Lift))
        .unwrap();
    run(lifted).unwrap();
    let (a, b) = (
        read_pc2(&d.path().join("plain.pc2")).unwrap(),
        read_pc2(&d.path().join("lifted.pc2")).unwrap(),
    );
    assert_eq!(a.frames.len(), 6);
    for (fa, fb) in a.frames.iter().zip(&b.frames) {
        for (p, q) in fa.iter().zip(fb) {
            assert_eq!([p[0], p[1] + 0.01, p[2]], *q);
        }
    }
    // A failing stage: the run's error names it and the frame; the cache is not left.
    let mut failing = config(&d.path().join("failed.pc2"));
    failing
        .insert_after("skin", CustomStage::new("gust", 1, |_| Fails))
        .unwrap();
    let e = run(failing).unwrap_err();
    assert!(
        e.contains("gust") && e.contains("frame 3") && e.contains("the wind died"),
        "{e}"
    );
    assert!(!d.path().join("failed.pc2").exists());
    // Only after a stage there is, under a name not taken.
    let mut c = config(&d.path().join("x.pc2"));
    let e = c
        .insert_after("level0", CustomStage::new("a", 1, |_| Lift))
        .unwrap_err();
    assert!(
        e.message.contains("no stage `level0`") && e.message.contains("skin, post"),
        "{e}"
    );
    c.insert_after("post", CustomStage::new("a", 1, |_| Lift)).unwrap();
    assert!(
        c.insert_after("a", CustomStage::new("a", 1, |_| Lift)).is_err(),
        "a name twice"
    );
    assert!(
        c.insert_after("skin", CustomStage::new("metrics", 1, |_| Lift))
            .is_err()
    );
    let names: Vec<&str> = c.drape.after_skin.iter().map(|s| s.name()).collect();
    assert_eq!(names, ["post", "a"]);
}
