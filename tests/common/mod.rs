//! Helpers of the end-to-end tests: the binary, the repo, the validators (installed once through
//! scripts/setup-tools.sh when missing: a test that quietly skips is not a test).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Mutex;

pub fn drape() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_drape"));
    c.current_dir(repo());
    c
}

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn motion(name: &str) -> PathBuf {
    repo().join("samples/motions").join(format!("humanoid3d_{name}.txt"))
}

static SETUP: Mutex<()> = Mutex::new(());

fn ensure(tool: &Path) {
    let _g = SETUP.lock().unwrap_or_else(|e| e.into_inner());
    if !tool.exists() {
        let st = Command::new("bash")
            .arg(repo().join("scripts/setup-tools.sh"))
            .status()
            .expect("run setup-tools.sh");
        assert!(st.success(), "scripts/setup-tools.sh failed");
    }
    assert!(tool.exists(), "{} missing after scripts/setup-tools.sh", tool.display());
}

/// The test virtualenv's python (usd-core, numpy).
pub fn python() -> PathBuf {
    let p = repo().join(".venv/bin/python");
    ensure(&p);
    ensure(&repo().join("node_modules/gltf-validator/package.json"));
    p
}

/// The test virtualenv's `openjd` (openjd-cli: checks and runs OpenJD job templates).
pub fn openjd() -> PathBuf {
    python();
    let p = repo().join(".venv/bin/openjd");
    ensure(&p);
    p
}

/// Runs `cmd`, panicking with its output unless it succeeds.
pub fn ok(cmd: &mut Command) -> Output {
    let out = cmd.output().expect("spawn");
    assert!(
        out.status.success(),
        "{cmd:?} failed ({:?}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs a validator script (python, or node for .cjs) and panics with its report if it fails.
pub fn validator(script: &str, args: &[&dyn AsRef<std::ffi::OsStr>]) -> String {
    let path = repo().join("tests/validators").join(script);
    let mut c = if script.ends_with(".cjs") {
        python();
        Command::new("node")
    } else {
        Command::new(python())
    };
    c.arg(path);
    for a in args {
        c.arg(a);
    }
    String::from_utf8_lossy(&ok(&mut c).stdout).into_owned()
}

/// Every file under `dir` (recursive), relative, sorted.
pub fn tree(dir: &Path) -> Vec<PathBuf> {
    fn walk(base: &Path, d: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                out.push(p.strip_prefix(base).unwrap().to_path_buf());
            }
        }
    }
    let mut v = Vec::new();
    if dir.exists() {
        walk(dir, dir, &mut v);
    }
    v.sort();
    v
}

/// A PC2 cache read from the published layout (header, then f32 samples), not by the formats crate:
/// frames of points.
pub fn read_pc2(path: &Path) -> Vec<Vec<[f32; 3]>> {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..12], b"POINTCACHE2\0", "{}", path.display());
    let i = |o: usize| i32::from_le_bytes(b[o..o + 4].try_into().unwrap()) as usize;
    let f = |o: usize| f32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    let (points, samples) = (i(16), i(28));
    assert_eq!(
        b.len(),
        32 + points * samples * 12,
        "{}: size and header disagree",
        path.display()
    );
    (0..samples)
        .map(|s| {
            (0..points)
                .map(|p| std::array::from_fn(|k| f(32 + ((s * points + p) * 3 + k) * 4)))
                .collect()
        })
        .collect()
}

/// Mean vertex distance between two animations of the same mesh, over all frames (mm): the paper's
/// V2V, computed here independently of `drape eval`.
pub fn v2v_mm(a: &[Vec<[f32; 3]>], b: &[Vec<[f32; 3]>]) -> f64 {
    assert_eq!(a.len(), b.len(), "frame counts differ");
    let mut s = 0.0;
    for (fa, fb) in a.iter().zip(b) {
        assert_eq!(fa.len(), fb.len(), "vertex counts differ");
        s += fa
            .iter()
            .zip(fb)
            .map(|(p, q)| ((0..3).map(|k| ((p[k] - q[k]) as f64).powi(2)).sum::<f64>()).sqrt())
            .sum::<f64>()
            / fa.len() as f64;
    }
    s / a.len() as f64 * 1000.0
}

/// The command failed with status 1 and its stderr names every one of `needles`.
pub fn refused(out: &Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    for n in needles {
        assert!(stderr.contains(n), "expected {n:?} in: {stderr}");
    }
}
