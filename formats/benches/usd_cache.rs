//! Benchmark: a farm-sized .usdc cache (default 1000 frames × 30,000 points, with normals and
//! extents) written by drape's crate writer and by usd-core's Python API (formats/benches/
//! usd_core_bench.py), same data bit for bit, same machine, one run each. Prints a table.
//!
//! `cargo bench -p drape-formats --bench usd_cache` (sizes: DRAPE_BENCH_FRAMES, DRAPE_BENCH_POINTS;
//! DRAPE_BENCH_CLIP_FRAMES adds a value-clip run; DRAPE_BENCH_DIR picks the file system, default
//! /dev/shm so the numbers measure the writers, not the disk). Needs the repo's .venv
//! (scripts/setup-tools.sh). drape fsyncs every file it writes; usd-core's Save does not, so the
//! table also gives usd-core's Save + fsync time.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use drape_formats::cache::{
    AnimatedMeshWriter, CacheMeta, MeshDesc, MeshFrame, MeshTopology, UsdCacheOptions, UsdCacheWriter, UsdEncoding,
};

const NX: usize = 200;

fn env(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// The same float32 data as usd_core_bench.py: grid base, per-point direction, t = f * 0.001.
struct Data {
    base: Vec<[f32; 3]>,
    dir: Vec<[f32; 3]>,
    n0: Vec<[f32; 3]>,
    e: Vec<[f32; 3]>,
    topology: MeshTopology,
}

fn data(points: usize) -> Data {
    let base = (0..points)
        .map(|i| [(i % NX) as f32 * 0.01, (i / NX) as f32 * 0.01, 0.0])
        .collect();
    let dir: Vec<[f32; 3]> = (0..points)
        .map(|i| [(i % 7) as f32 - 3.0, (i % 5) as f32 - 2.0, (i % 3) as f32 - 1.0])
        .collect();
    let e = dir.iter().map(|d| d.map(|x| x * 0.5)).collect();
    let mut tris = Vec::new();
    for r in 0..points / NX - 1 {
        for c in 0..NX - 1 {
            let a = (r * NX + c) as u32;
            let nx = NX as u32;
            tris.push([a, a + 1, a + nx + 1]);
            tris.push([a, a + nx + 1, a + nx]);
        }
    }
    Data {
        base,
        dir,
        n0: vec![[0.0, 0.0, 1.0]; points],
        e,
        topology: MeshTopology::triangles(points, &tris),
    }
}

fn frame(d: &Data, f: usize, p: &mut Vec<[f32; 3]>, n: &mut Vec<[f32; 3]>) {
    let t = f as f32 * 0.001f32;
    p.clear();
    p.extend(
        d.base
            .iter()
            .zip(&d.dir)
            .map(|(b, v)| [b[0] + v[0] * t, b[1] + v[1] * t, b[2] + v[2] * t]),
    );
    n.clear();
    n.extend(
        d.n0.iter()
            .zip(&d.e)
            .map(|(b, v)| [b[0] + v[0] * t, b[1] + v[1] * t, b[2] + v[2] * t]),
    );
}

/// Writes the cache; returns (seconds spent in the writer, total bytes of the files written).
fn drape(path: &Path, d: &Data, frames: usize, clip_frames: Option<usize>) -> (f64, u64) {
    let meta = CacheMeta {
        root_name: "Root".into(),
        provenance: vec![],
        fps: 30.0,
        start_frame: 0,
        meshes: vec![MeshDesc {
            name: "garment".into(),
            topology: d.topology.clone(),
            has_normals: true,
            has_velocities: false,
        }],
    };
    let (mut p, mut n) = (Vec::new(), Vec::new());
    let mut busy = 0.0;
    let t = Instant::now();
    let opts = UsdCacheOptions {
        encoding: UsdEncoding::Usdc,
        clip_frames,
    };
    let mut w: Box<dyn AnimatedMeshWriter> = Box::new(UsdCacheWriter::create(path, &meta, opts).unwrap());
    busy += t.elapsed().as_secs_f64();
    for f in 0..frames {
        frame(d, f, &mut p, &mut n);
        let t = Instant::now();
        w.write_frame(&[MeshFrame {
            points: &p,
            normals: Some(&n),
            velocities: None,
        }])
        .unwrap();
        busy += t.elapsed().as_secs_f64();
    }
    let t = Instant::now();
    let files = w.finish().unwrap();
    busy += t.elapsed().as_secs_f64();
    (busy, files.iter().map(|f| std::fs::metadata(f).unwrap().len()).sum())
}

/// The process's peak resident set (VmHWM), MB.
fn peak_rss_mb() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kb = s
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok());
    kb.unwrap_or(0.0) / 1024.0
}

/// Flushes dirty pages (untimed) so no run pays for the previous run's write-back.
fn sync() {
    let _ = Command::new("sync").status();
}

fn python(args: &[&std::ffi::OsStr]) -> serde_json::Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let py = root.join(".venv/bin/python");
    let out = Command::new(&py)
        .arg(root.join("formats/benches/usd_core_bench.py"))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{} (run scripts/setup-tools.sh): {e}", py.display()));
    assert!(
        out.status.success(),
        "usd-core bench failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("usd-core bench JSON")
}

fn main() {
    let frames = env("DRAPE_BENCH_FRAMES", 1000);
    let points = env("DRAPE_BENCH_POINTS", 30_000) / NX * NX;
    let clip = std::env::var("DRAPE_BENCH_CLIP_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok());
    let fs = std::env::var("DRAPE_BENCH_DIR").unwrap_or_else(|_| {
        if Path::new("/dev/shm").is_dir() {
            "/dev/shm".into()
        } else {
            std::env::temp_dir().display().to_string()
        }
    });
    let dir = tempfile::tempdir_in(&fs).unwrap();
    let d = data(points);

    // usd-core first, then drape: each run starts with the page cache's dirty data flushed.
    let theirs = dir.path().join("usd_core.usdc");
    sync();
    let (f, p, nx) = (frames.to_string(), points.to_string(), NX.to_string());
    let r = python(&[theirs.as_os_str(), f.as_ref(), p.as_ref(), nx.as_ref()]);
    let t_core = r["usd_core_seconds"].as_f64().unwrap();
    let t_core_sync = t_core + r["usd_core_fsync_seconds"].as_f64().unwrap();
    let b_core = r["usd_core_bytes"].as_u64().unwrap();
    sync();
    let ours = dir.path().join("drape.usdc");
    let (t_ours, b_ours) = drape(&ours, &d, frames, None);
    let clipped = clip.map(|c| {
        sync();
        drape(&dir.path().join("clips.usdc"), &d, frames, Some(c))
    });
    let same = python(&["--compare".as_ref(), ours.as_os_str(), theirs.as_os_str(), f.as_ref()]);

    let mb = |b: u64| b as f64 / 1e6;
    println!("\n.usdc cache, {frames} frames x {points} points (points + normals + extent per frame), files in {fs}");
    println!("| writer | seconds | MB written | MB/s | usd-core Save / this | usd-core Save+fsync / this |");
    println!("|---|---:|---:|---:|---:|---:|");
    let v = &r["usd_core_version"];
    let row = |name: &str, t: f64, b: u64| {
        println!(
            "| {name} | {t:.2} | {:.1} | {:.0} | {:.2}x | {:.2}x |",
            mb(b),
            mb(b) / t,
            t_core / t,
            t_core_sync / t
        )
    };
    row(&format!("usd-core {v} Python API, Save"), t_core, b_core);
    row(&format!("usd-core {v} Python API, Save + fsync"), t_core_sync, b_core);
    row("drape, single layer (fsync)", t_ours, b_ours);
    if let (Some((t, b)), Some(c)) = (clipped, clip) {
        row(&format!("drape, {c}-frame value clips (fsync)"), t, b);
    }
    let delta = b_ours as i64 - b_core as i64;
    println!(
        "peak RSS: usd-core process {:.0} MB, drape bench process {:.0} MB",
        r["usd_core_peak_rss_mb"].as_f64().unwrap_or(0.0),
        peak_rss_mb()
    );
    println!(
        "\nsame samples in both files: {}; drape {b_ours} bytes vs usd-core {b_core} bytes ({delta:+})",
        same["same_samples"]
    );
}
