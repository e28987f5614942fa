//! Throughput and memory of the drape graph (issue 4 §5). Prints tables; run with
//!
//! ```sh
//! cargo bench -p drape-stages --bench drape_graph            # baseline + small model, memory 100 vs 10,000
//! DRAPE_BENCH_PAPER=1 cargo bench -p drape-stages --bench drape_graph   # also the paper config
//! ```
//!
//! Model timings use randomly initialised weights of the shipped configs: the cost of a forward pass
//! does not depend on the weights' values. Peak memory is each child process's VmHWM (the graph run in
//! a fresh process on a motion looped to N frames, writing a clipped .usdc and a .pc2).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use drape_body::default_body::default_body;
use drape_model::burn::prelude::Device;
use drape_model::{BackendKind, PyramidConfig, checkpoint};
use drape_stages::drape::{self, GraphOptions};
use drape_stages::garment::{BodyAssets, GarmentSpec};
use drape_stages::pyramids::ModelSet;
use drape_stages::sequence::{FrameRange, RunOptions, SequenceSpec};

fn samples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../samples")
}

/// A DeepMimic clip looped to `frames` frames.
fn looped_motion(dir: &Path, frames: usize) -> PathBuf {
    let text = std::fs::read_to_string(samples().join("motions/humanoid3d_walk.txt")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let src = v["Frames"].as_array().unwrap().clone();
    let out: Vec<serde_json::Value> = (0..frames).map(|i| src[i % src.len()].clone()).collect();
    v["Frames"] = serde_json::Value::Array(out);
    let p = dir.join(format!("walk_x{frames}.txt"));
    std::fs::write(&p, v.to_string()).unwrap();
    p
}

fn run(
    motion: &Path,
    garment: &str,
    frames: Option<&str>,
    model: Option<Arc<ModelSet>>,
    outputs: Vec<PathBuf>,
) -> drape_stages::pipeline::RunReport {
    let opts = RunOptions {
        assets: Arc::new(BodyAssets::new(default_body().unwrap())),
        betas: vec![],
        model,
        levels: None,
        with_body: false,
        clean_temporaries: true,
    };
    let spec = SequenceSpec {
        name: garment.into(),
        motion: motion.into(),
        garment: GarmentSpec::parse(garment).unwrap(),
        frames: frames.map(|f| FrameRange::parse(f).unwrap()).unwrap_or_default(),
        seed: 1,
        outputs: outputs
            .into_iter()
            .map(|p| drape_stages::output::Output::new(p).unwrap())
            .collect(),
        rate: None,
    };
    let g = GraphOptions {
        clip_frames: Some(250),
        ..GraphOptions::default()
    };
    let r = drape::build(vec![spec], opts, &g, None).unwrap();
    let report = r.graph.run().unwrap();
    assert!(r.log.lock().unwrap().failed.is_empty());
    report
}

fn vm_hwm_kib() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap();
    s.lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

fn child_memory(frames: usize) {
    let dir = tempfile::tempdir().unwrap();
    let m = looped_motion(dir.path(), frames);
    let t = Instant::now();
    let report = run(
        &m,
        "t-shirt",
        None,
        None,
        vec![
            dir.path().join("x.usdc"),
            dir.path().join("x.pc2"),
            dir.path().join("x.png"),
        ],
    );
    println!(
        "{frames} {} {:.1} {:.2}",
        vm_hwm_kib(),
        report.frames_per_second(),
        t.elapsed().as_secs_f64()
    );
}

fn main() {
    // As the drape binary does (stages/src/memory.rs).
    drape_stages::memory::single_malloc_arena();
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--child-memory") {
        child_memory(args[i + 1].parse().unwrap());
        return;
    }
    let walk = samples().join("motions/humanoid3d_walk.txt");
    let tmp = tempfile::tempdir().unwrap();
    println!("drape graph throughput (walk clip, outputs .usdc + .pc2 on a temporary folder)");
    println!("{:<28} {:>8} {:>10} {:>10}", "mode", "frames", "frames/s", "ms/frame");
    let mut reports = Vec::new();
    for garment in ["t-shirt", "dress"] {
        let out = vec![tmp.path().join("b.usdc"), tmp.path().join("b.pc2")];
        let r = run(&walk, garment, None, None, out);
        println!(
            "{:<28} {:>8} {:>10.1} {:>10.2}",
            format!("baseline {garment}"),
            r.frames,
            r.frames_per_second(),
            1e3 / r.frames_per_second()
        );
        reports.push((format!("baseline {garment}"), r));
    }
    let mut configs = vec![("small", PyramidConfig::small())];
    if std::env::var_os("DRAPE_BENCH_PAPER").is_some() {
        configs.push(("paper", PyramidConfig::paper()));
    }
    for (name, config) in configs {
        let dir = tmp.path().join(name);
        checkpoint::save_pyramid(&config.init(&Device::flex()), &config, &dir).unwrap();
        let set = Arc::new(ModelSet::open(&dir, BackendKind::Flex).unwrap());
        let frames = if name == "paper" { "0..8" } else { "0..24" };
        let out = vec![tmp.path().join("m.usdc")];
        let r = run(&walk, "t-shirt", Some(frames), Some(set), out);
        println!(
            "{:<28} {:>8} {:>10.2} {:>10.1}",
            format!("model {name} t-shirt"),
            r.frames,
            r.frames_per_second(),
            1e3 / r.frames_per_second()
        );
        reports.push((format!("model {name} t-shirt"), r));
    }
    for (name, r) in &reports {
        println!("\n{name}:\n{r}");
    }
    println!("\npeak memory by sequence length (baseline t-shirt, .usdc in 250-frame clips + .pc2 + .png)");
    println!(
        "{:>8} {:>14} {:>10} {:>8}",
        "frames", "peak RSS MiB", "frames/s", "wall s"
    );
    let exe = std::env::current_exe().unwrap();
    for frames in [100usize, 10_000] {
        let out = std::process::Command::new(&exe)
            .args(["--child-memory", &frames.to_string()])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let line = String::from_utf8_lossy(&out.stdout);
        let v: Vec<&str> = line.split_whitespace().collect();
        let kib: f64 = v[1].parse().unwrap();
        println!("{:>8} {:>14.1} {:>10} {:>8}", v[0], kib / 1024.0, v[2], v[3]);
    }
}
