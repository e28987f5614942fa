//! A Rust program embedding drape with a stage of its own (issue 16 §2): the run config `drape run`
//! would build from `--motion walk --garment shorts --baseline --out OUT.pc2`, a stage inserted after
//! skin that lifts the garment by 1 cm, the graph built and run, the frames read back.
//!
//!     cargo run --release -p drape-stages --example custom_stage -- /tmp/lifted.pc2

use drape_stages::config::{DrapeSettings, RunConfig};
use drape_stages::custom::{CustomStage, FrameStage};
use drape_stages::frame::DrapedFrame;
use drape_stages::garment::GarmentSpec;
use drape_stages::graph_file::GraphShape;
use drape_stages::output::Output;
use drape_stages::pipeline::CancelToken;
use drape_stages::sequence::{FrameRange, SequenceSpec};

/// Lifts the garment by `metres` (the push-out after it still keeps it off the body).
struct Lift {
    metres: f32,
}

impl FrameStage for Lift {
    fn apply(&mut self, mut f: DrapedFrame) -> Result<DrapedFrame, drape_stages::error::BoxError> {
        f.garment.iter_mut().for_each(|p| p[1] += self.metres);
        Ok(f)
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "lifted.pc2".into());
    let motion = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../samples/motions/humanoid3d_walk.txt");
    let mut config = RunConfig {
        sequences: vec![SequenceSpec {
            name: "walk_shorts".into(),
            motion,
            garment: GarmentSpec::parse("shorts")?,
            frames: FrameRange::parse("0..30")?,
            seed: 0,
            outputs: vec![Output::new(&out)?],
            rate: None,
        }],
        drape: DrapeSettings {
            baseline: true,
            ..DrapeSettings::default()
        },
        device: "cpu".into(),
        thresholds: Default::default(),
        clean_temporaries: true,
        graph: GraphShape::default(),
    };
    config.insert_after("skin", CustomStage::new("lift", 2, |_worker| Lift { metres: 0.01 }))?;
    let prepared = config.prepare()?;
    let run = drape_stages::drape::build(config.sequences, prepared.run, &prepared.graph, None)?;
    let report = run.graph.run_with(&CancelToken::new(), |_| {})?;
    println!("{report}");
    println!("wrote {out}");
    Ok(())
}
