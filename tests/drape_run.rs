//! `drape run` end to end: the caches it writes agree with each other (usd-core, an own GLB reader,
//! numpy's PC2), validate (UsdValidation, the Khronos glTF validator), and hold the drape an independent
//! computation gives; bad inputs fail with the file named and leave nothing behind.

mod common;

use std::path::Path;

use common::{drape, motion, ok, repo, tree, validator};
use drape_stages::body::default_body::default_body;
use drape_stages::body::{retarget, skin};
use drape_stages::formats::cache::read_pc2;
use drape_stages::formats::motion::read_motion;
use drape_stages::garment::{BodyAssets, GarmentSpec};

const FRAMES: usize = 12;

/// The baseline drape of garment `kind` on motion `m` frames 0..FRAMES, computed without the stages:
/// the body's template with the garment's rest positions at the garment's vertices, skinned by the
/// body crate's own forward kinematics and blend skinning of whole poses (global orientation
/// included; the stages skin in canonical space and restore the orientation after).
fn reference_baseline(m: &Path, kind: &str) -> Vec<Vec<[f32; 3]>> {
    let model = default_body().unwrap();
    let assets = BodyAssets::new(model.clone());
    let g = assets.garment(&GarmentSpec::parse(kind).unwrap()).unwrap().garment;
    let mut dressed = model.template.clone();
    for (i, &v) in g.vertices.iter().enumerate() {
        dressed[v as usize] = g.rest[i];
    }
    let joints = model.joints(&[]);
    let motion = read_motion(m).unwrap();
    retarget::retarget(&model, &[], &motion, 0..FRAMES)
        .unwrap()
        .iter()
        .map(|pose| {
            let world = skin::forward_kinematics(&model.parents, &joints, pose);
            let posed = skin::blend(&model, &dressed, &joints, &world);
            g.vertices.iter().map(|&v| posed[v as usize].to_array()).collect()
        })
        .collect()
}

#[test]
fn baseline_caches_agree_validate_and_match_an_independent_skinning() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = drape()
        .args([
            "run",
            "--garment",
            "t-shirt",
            "--baseline",
            "--with-body",
            "--no-push-out",
        ])
        .arg("--motion")
        .arg(motion("walk"))
        .args(["--frames", &format!("0..{FRAMES}")])
        .arg("--out")
        .arg(d.join("walk.usdc"))
        .arg("--out")
        .arg(d.join("walk.glb"))
        .arg("--out")
        .arg(d.join("walk.pc2"))
        .arg("--out")
        .arg(d.join("walk.png"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("jitter") && stdout.contains("walk_t-shirt"), "{stdout}");
    assert_eq!(
        tree(d),
        ["walk.body.pc2", "walk.glb", "walk.pc2", "walk.png", "walk.usdc"].map(std::path::PathBuf::from),
        "exactly the outputs, no temporaries"
    );
    let report = validator(
        "drape_outputs_check.py",
        &[
            &d.join("walk.pc2"),
            &FRAMES.to_string(),
            &"--usd",
            &d.join("walk.usdc"),
            &"--glb",
            &d.join("walk.glb"),
            &"--body-pc2",
            &d.join("walk.body.pc2"),
            // DeepMimic's walk stores a frame time of 0.0333 s: 30 fps exactly, not 30.03.
            &"--expect-fps",
            &"30",
        ],
    );
    assert!(report.contains("\"usd_validation_errors\": 0"), "{report}");
    // Velocities were checked against the PC2's points on both meshes (the script fails otherwise).
    for k in ["usd_garment_velocity_max_error", "usd_body_velocity_max_error"] {
        assert!(report.contains(k), "{report}");
    }
    validator("gltf_check.cjs", &[&d.join("walk.glb")]);

    // The garment is the template skinned with the body, to float precision of two code paths.
    let want = reference_baseline(&motion("walk"), "t-shirt");
    let got = read_pc2(&d.join("walk.pc2")).unwrap();
    assert_eq!(got.frames.len(), FRAMES);
    let mut worst = 0f32;
    for (g, w) in got.frames.iter().zip(&want) {
        for (a, b) in g.iter().zip(w) {
            worst = worst.max((0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f32::max));
        }
    }
    assert!(worst < 1e-4, "baseline garment differs from the reference by {worst} m");
    // The body mesh is the posed body.
    let model = default_body().unwrap();
    let m = read_motion(&motion("walk")).unwrap();
    let pose = retarget::retarget(&model, &[], &m, 5..6).unwrap().remove(0);
    let body = model.pose(&[], &pose).vertices;
    let got_body = &read_pc2(&d.join("walk.body.pc2")).unwrap().frames[5];
    let e = got_body
        .iter()
        .zip(&body)
        .map(|(a, b)| (glam::Vec3::from(*a) - *b).length())
        .fold(0.0, f32::max);
    assert!(e < 1e-5, "body frame 5 off by {e} m");
}

#[test]
fn bad_inputs_name_the_file_and_leave_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let broken = d.join("broken.txt");
    std::fs::write(&broken, "{\"Loop\": \"none\", \"Frames\": [[0.03, 1, 2]]}").unwrap();
    let (x, xb) = (d.join("x.pc2"), d.join("x.body.pc2"));
    let (x, xb) = (x.to_str().unwrap(), xb.to_str().unwrap());
    let cases: [(&[&str], &str); 5] = [
        (&["--motion", "/nonexistent/walk.bvh"], "/nonexistent/walk.bvh"),
        (&["--motion", broken.to_str().unwrap()], "broken.txt"),
        (&["--garment", "poncho"], "poncho"),
        (&["--frames", "5..1"], "frames"),
        // Two outputs that are one file: the PC2's body cache and the second --out.
        (&["--with-body", "--out", x, "--out", xb], "both write"),
    ];
    for (args, named) in cases {
        let mut c = drape();
        c.args(["run", "--baseline", "--out"]).arg(d.join("out.usdc"));
        let has = |f: &str| args.contains(&f);
        if !has("--motion") {
            c.arg("--motion").arg(motion("walk"));
        }
        if !has("--garment") {
            c.args(["--garment", "t-shirt"]);
        }
        let out = c.args(args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(
            stderr.contains(named),
            "{args:?}: the error should name {named}: {stderr}"
        );
        assert_eq!(tree(d), [std::path::PathBuf::from("broken.txt")], "{args:?} left files");
    }
    // K samples of a deterministic baseline would all be the same: refused.
    let out = drape()
        .args(["run", "--baseline", "--samples", "2", "--garment", "t-shirt", "--out"])
        .arg(d.join("x.pc2"))
        .arg("--motion")
        .arg(motion("walk"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("deterministic"));
}

#[test]
fn the_default_run_says_what_drapes_the_shorts() {
    let dir = tempfile::tempdir().unwrap();
    let out = ok(drape()
        .args(["run", "--garment", "shorts", "--frames", "0..3", "--out"])
        .arg(dir.path().join("s.pc2"))
        .arg("--motion")
        .arg(motion("kick")));
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    if repo().join("samples/models/trained/body/card.json").is_file() {
        // Weights ship (tests/shipped_model.rs measures them): the shorts are on their card.
        assert!(
            stdout.contains("draped with the model samples/models/trained/body"),
            "{stdout}"
        );
    } else {
        assert!(stderr.contains("falling back to the baseline"), "{stderr}");
    }
    assert_eq!(read_pc2(&dir.path().join("s.pc2")).unwrap().frames.len(), 3);
}

/// `--fps`: the motion resampled to a new rate over the same time span (every second frame at 60 fps
/// is a frame of the 30 fps run, the ones between lie between their neighbours), or with `--retime` its
/// frames kept and played at the new rate; the USD states the rate (usd-core) and its velocities follow.
#[test]
fn fps_resamples_or_retimes_the_motion() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = |name: &str, extra: &[&str]| {
        ok(drape()
            .args([
                "--quiet",
                "run",
                "--baseline",
                "--garment",
                "shorts",
                "--with-body",
                "--no-push-out",
            ])
            .arg("--motion")
            .arg(motion("walk"))
            .args(extra)
            .arg("--out")
            .arg(d.join(format!("{name}.pc2")))
            .arg("--out")
            .arg(d.join(format!("{name}.usda"))));
        (
            read_pc2(&d.join(format!("{name}.pc2"))).unwrap().frames,
            read_pc2(&d.join(format!("{name}.body.pc2"))).unwrap().frames,
        )
    };
    let (g30, b30) = run("a", &["--frames", "0..10"]);
    let (g60, b60) = run("b", &["--fps", "60", "--frames", "0..19"]);
    let (g24, _) = run("c", &["--fps", "24", "--retime", "--frames", "0..10"]);
    assert_eq!((g30.len(), g60.len(), g24.len()), (10, 19, 10));
    let dist = |a: &[[f32; 3]], b: &[[f32; 3]]| {
        a.iter()
            .zip(b)
            .map(|(p, q)| (glam::Vec3::from(*p) - glam::Vec3::from(*q)).length())
            .fold(0.0f32, f32::max)
    };
    for i in 0..10 {
        assert!(
            dist(&b60[2 * i], &b30[i]) < 1e-5,
            "60 fps frame {} is 30 fps frame {i}",
            2 * i
        );
        assert!(dist(&g60[2 * i], &g30[i]) < 1e-5);
        assert_eq!(g24[i], g30[i], "retimed frames are the motion's own");
    }
    for i in 0..9 {
        // A frame halfway lies between its neighbours: nearer each than they are to each other.
        let (m, a, b) = (&b60[2 * i + 1], &b30[i], &b30[i + 1]);
        let span = dist(a, b);
        assert!(
            span > 1e-3 && dist(m, a) < 0.6 * span && dist(m, b) < 0.6 * span,
            "frame {}",
            2 * i + 1
        );
    }
    for (name, frames, fps) in [("b", 19, "60"), ("c", 10, "24")] {
        validator(
            "drape_outputs_check.py",
            &[
                &d.join(format!("{name}.pc2")),
                &frames.to_string(),
                &"--usd",
                &d.join(format!("{name}.usda")),
                &"--body-pc2",
                &d.join(format!("{name}.body.pc2")),
                &"--expect-fps",
                &fps,
            ],
        );
    }
    // The layer says where it came from (customLayerData, the motion as an absolute path).
    let usda = std::fs::read_to_string(d.join("b.usda")).unwrap();
    let want = format!(
        "string motion = \"{}\"",
        motion("walk").canonicalize().unwrap().display()
    );
    assert!(
        usda.contains("dictionary drape = {") && usda.contains(&want),
        "no provenance in the layer"
    );
    assert!(usda.contains("string draped_with = \"baseline\""));
    // A rate that is no rate fails before any work.
    let out = drape()
        .args(["run", "--baseline", "--garment", "shorts", "--fps", "0", "--out"])
        .arg(d.join("z.pc2"))
        .arg("--motion")
        .arg(motion("walk"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--fps"));
    assert!(!d.join("z.pc2").exists());
}

/// What a run killed with SIGKILL left (temporaries `.NAME.PID.N.tmp` of a process that is gone, also
/// in a USD's value-clip folder) is removed by the next run of the same outputs; a live process's
/// temporaries are left alone.
#[test]
fn a_rerun_removes_what_a_killed_run_left() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A PID that is surely gone: a child that has exited and been reaped.
    let mut c = std::process::Command::new("true").spawn().unwrap();
    let dead = c.id();
    c.wait().unwrap();
    let live = std::process::id();
    std::fs::create_dir_all(d.join("w.clips")).unwrap();
    let stale = [
        d.join(format!(".w.usdc.{dead}.0.tmp")),
        d.join(format!(".w.pc2.{dead}.3.tmp")),
        d.join(format!("w.clips/.chunk_00000.usdc.{dead}.1.tmp")),
    ];
    let kept = d.join(format!(".w.usdc.{live}.0.tmp"));
    for p in stale.iter().chain([&kept]) {
        std::fs::write(p, vec![0u8; 1024]).unwrap();
    }
    ok(drape()
        .args([
            "--quiet",
            "run",
            "--baseline",
            "--garment",
            "shorts",
            "--frames",
            "0..4",
            "--clip-frames",
            "2",
        ])
        .arg("--motion")
        .arg(motion("walk"))
        .arg("--out")
        .arg(d.join("w.usdc"))
        .arg("--out")
        .arg(d.join("w.pc2")));
    for p in &stale {
        assert!(!p.exists(), "{} is still there", p.display());
    }
    assert!(kept.exists(), "a live process's temporary was removed");
    assert!(d.join("w.usdc").is_file() && d.join("w.pc2").is_file());
}
