//! End-to-end checks of the `drape` binary: version, farm commands' bad input, the demo run, Ctrl-C.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn drape() -> Command {
    Command::new(env!("CARGO_BIN_EXE_drape"))
}

#[test]
fn version_is_the_crate_version() {
    let out = drape().arg("--version").output().unwrap();
    assert!(out.status.success());
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        format!("drape {}", env!("CARGO_PKG_VERSION"))
    );
}

#[test]
fn farm_commands_name_a_missing_job_file_and_fail() {
    // Every subcommand is built now; a bad call fails loudly with the file named, never a silent success.
    for args in [
        &["farm", "openjd", "no-such-job.toml", "--out", "bundle"][..],
        &["chunk", "no-such-job.toml", "--item", "a", "--frames", "0..8"][..],
        &["stitch", "no-such-job.toml"][..],
    ] {
        let out = drape().args(args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains("no-such-job.toml"), "{args:?}: {stderr}");
    }
}

#[test]
fn demo_reports_stages_and_bottleneck_without_a_progress_bar_off_terminal() {
    let out = drape()
        .args(["demo", "--frames", "40", "--sequences", "3"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stdout.contains("demo: 120 frames"), "{stdout}");
    for stage in ["read motion", "pose", "level 0", "level 3", "skin", "stats", "validate"] {
        assert!(stderr.contains(stage), "summary lacks '{stage}': {stderr}");
    }
    assert!(
        stderr.contains("120 frames in") && stderr.contains("bottleneck: '"),
        "{stderr}"
    );
    // stderr is a pipe here: no progress bar, so no carriage returns or escape sequences.
    assert!(
        !stderr.contains('\r') && !stderr.contains('\u{1b}'),
        "progress bar drawn off a terminal"
    );

    let quiet = drape().args(["demo", "--frames", "40", "--quiet"]).output().unwrap();
    assert!(quiet.status.success());
    assert!(
        quiet.stdout.is_empty() && quiet.stderr.is_empty(),
        "--quiet printed something"
    );
}

/// Send `signal` (`INT`, `TERM`) to `child` and wait for it to end, at most `within`: its status and
/// stderr.
fn signal_and_wait(
    child: &mut std::process::Child,
    signal: &str,
    within: Duration,
) -> (std::process::ExitStatus, String) {
    let kill = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let t0 = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        assert!(
            t0.elapsed() < within,
            "drape did not stop within {within:?} of SIG{signal}"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    (status, stderr)
}

#[test]
fn ctrl_c_cancels_the_run_with_status_130() {
    let mut child = drape()
        .args(["demo", "--frames", "100000000", "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(400));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the demo ended before it could be interrupted"
    );
    let (status, stderr) = signal_and_wait(&mut child, "INT", Duration::from_secs(5));
    assert_eq!(status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("cancelled"), "{stderr}");
}

/// The spin clip 30 times over (3,210 frames at 30 fps) in `dir`: seconds of work for any command on
/// any machine, so that a signal surely arrives mid-run.
fn long_clip(dir: &std::path::Path) -> std::path::PathBuf {
    let spin = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("samples/motions/humanoid3d_spin.txt");
    let clip: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(spin).unwrap()).unwrap();
    let frames: Vec<serde_json::Value> = (0..30)
        .flat_map(|_| clip["Frames"].as_array().unwrap().clone())
        .collect();
    let long = dir.join("long.txt");
    std::fs::write(&long, serde_json::json!({"Loop": "none", "Frames": frames}).to_string()).unwrap();
    long
}

/// SIGTERM (what farm schedulers and Kubernetes send first) cancels a `drape run` like Ctrl-C: a message,
/// status 130, and none of its outputs or temporaries left behind.
#[test]
fn sigterm_cancels_a_run_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let input = tempfile::tempdir().unwrap();
    let long = long_clip(input.path());
    let mut child = drape()
        .args(["run", "--baseline", "--garment", "shorts", "--with-body", "--quiet"])
        .arg("--motion")
        .arg(&long)
        .arg("--out")
        .arg(d.join("w.usdc"))
        .arg("--out")
        .arg(d.join("w.glb"))
        .arg("--out")
        .arg(d.join("w.pc2"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before it could be terminated"
    );
    let (status, stderr) = signal_and_wait(&mut child, "TERM", Duration::from_secs(10));
    assert_eq!(status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("cancelled"), "{stderr}");
    let left: Vec<_> = std::fs::read_dir(d).unwrap().flatten().map(|e| e.file_name()).collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// A command that does not poll for cancellation (here `drape preview`, rendering many frames) exits at
/// once on SIGTERM with status 130 instead of ignoring it and running on.
#[test]
fn sigterm_stops_a_command_that_cannot_cancel_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let long = long_clip(dir.path());
    let mut child = drape()
        .args(["--quiet", "preview", "--count", "3000"])
        .arg("--motion")
        .arg(&long)
        .arg("--out")
        .arg(dir.path().join("p.png"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(700));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the preview ended before it could be terminated"
    );
    // Within 2 s: it exits at once instead of rendering on.
    let (status, stderr) = signal_and_wait(&mut child, "TERM", Duration::from_secs(2));
    assert_eq!(status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("cancelled"), "{stderr}");
}

#[test]
fn garment_register_keeps_its_files_in_out_and_never_over_its_input() {
    let dir = tempfile::tempdir().unwrap();
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let src = dir.path().join("coat.obj");
    std::fs::copy(repo.join("samples/garments/shorts.obj"), &src).unwrap();
    let out = dir.path().join("a/b/out");
    let run = |args: &[&str]| {
        drape()
            .args(["garment", "register", "--obj"])
            .arg(&src)
            .arg("--out")
            .arg(&out)
            .args(args)
            .output()
            .unwrap()
    };
    // A name with a path in it, or control characters, is refused before any work, naming it.
    for (name, why) in [
        ("../../x", "path separator"),
        ("a\tb", "control characters"),
        ("..", "directory"),
    ] {
        let o = run(&["--name", name]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{name:?}: {err}");
        assert!(err.contains("garment name") && err.contains(why), "{name:?}: {err}");
    }
    assert!(
        !dir.path().join("a/x.obj").exists() && !out.exists(),
        "something was written"
    );
    // Registering an OBJ into its own folder under its own name would overwrite it: refused, input
    // unchanged.
    let before = std::fs::read(&src).unwrap();
    let o = drape()
        .args(["garment", "register", "--obj"])
        .arg(&src)
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("overwrite"), "{err}");
    assert_eq!(std::fs::read(&src).unwrap(), before);
    // A plain name writes NAME.obj and its mask inside --out.
    let o = run(&["--name", "coat2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("coat2.obj").is_file() && out.join("coat2.garment.json").is_file());
}

/// Honest messages (issue 17 class 6): a missing or folder input says so in the OS's words before any
/// work (no graph is built, nothing is printed on stdout), and an upper-case extension is the same
/// format everywhere (accepted up front means written, never refused later).
#[test]
fn missing_inputs_say_why_before_work_and_upper_case_extensions_are_formats() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.bvh");
    std::fs::create_dir(dir.path().join("folder.bvh")).unwrap();
    for (motion, reason) in [
        (missing, "No such file"),
        (dir.path().join("folder.bvh"), "is a folder"),
    ] {
        let out = drape()
            .args(["run", "--garment", "t-shirt", "--baseline", "--motion"])
            .arg(&motion)
            .arg("--out")
            .arg(dir.path().join("a.usdc"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains("--motion") && stderr.contains(reason), "{stderr}");
        assert!(
            out.stdout.is_empty(),
            "work was started: {}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
    let walk = dir.path().join("WALK.TXT");
    std::fs::copy(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("samples/motions/humanoid3d_walk.txt"),
        &walk,
    )
    .unwrap();
    let usd = dir.path().join("POSE.USDC");
    let out = drape()
        .args(["body", "pose", "--quiet", "--frames", "0..2", "--motion"])
        .arg(&walk)
        .arg("--out")
        .arg(&usd)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(&std::fs::read(&usd).unwrap()[..8], b"PXR-USDC", "not a crate file");
}

/// Shape coefficients are checked before work (issue 17 class 4): too many, non-finite or beyond the
/// shape space's ±5 σ are refused naming `--betas` (a NaN was blamed on the motion, ±50 ran), while a
/// shape inside the range drapes.
#[test]
fn out_of_range_betas_are_refused_before_work() {
    let dir = tempfile::tempdir().unwrap();
    let walk = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("samples/motions/humanoid3d_walk.txt");
    let run = |betas: &str| {
        drape()
            .args([
                "run",
                "--quiet",
                "--garment",
                "shorts",
                "--baseline",
                "--frames",
                "0..2",
            ])
            .arg(format!("--betas={betas}"))
            .arg("--motion")
            .arg(&walk)
            .arg("--out")
            .arg(dir.path().join("b.pc2"))
            .output()
            .unwrap()
    };
    let many = vec!["0.1"; 40].join(",");
    for (betas, needle) in [
        ("50", "±5"),
        ("NaN", "not a finite"),
        ("-6", "±5"),
        (many.as_str(), "40 shape"),
    ] {
        let out = run(betas);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "--betas {betas}: {stderr}");
        assert!(
            stderr.contains("--betas") && stderr.contains(needle),
            "--betas {betas}: {stderr}"
        );
        assert!(!dir.path().join("b.pc2").exists(), "--betas {betas} wrote a cache");
    }
    let out = run("2.5,-1");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}
