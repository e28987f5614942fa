//! End-to-end checks of `drape simulate` and `drape dataset simulate`: the caches read back (PC2 by the
//! formats reader, a second reader written here from the published layout), the index is complete and
//! resumable, failures are listed and fail the run, and nothing partial is left behind.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn drape() -> Command {
    Command::new(env!("CARGO_BIN_EXE_drape"))
}

fn motion(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("samples/motions/humanoid3d_{name}.txt"))
}

/// A PC2 reader from the published layout (not the formats crate's): header, then f32 samples.
fn read_pc2_independently(path: &Path) -> (usize, f32, Vec<Vec<[f32; 3]>>) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..12], b"POINTCACHE2\0");
    let i = |o: usize| i32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    let f = |o: usize| f32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    let (points, start, samples) = (i(16) as usize, f(20), i(28) as usize);
    assert_eq!(b.len(), 32 + points * samples * 12, "file size matches the header");
    let frames = (0..samples)
        .map(|s| {
            (0..points)
                .map(|p| std::array::from_fn(|k| f(32 + ((s * points + p) * 3 + k) * 4)))
                .collect()
        })
        .collect();
    (points, start, frames)
}

fn obj_vertex_count(path: &Path) -> usize {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| l.starts_with("v "))
        .count()
}

#[test]
fn simulate_writes_a_pc2_of_the_template_and_prints_quality() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("walk.pc2");
    let run = drape()
        .args([
            "simulate",
            "--garment",
            "shorts",
            "--fabric",
            "denim",
            "--frames",
            "3..11",
            "--with-body",
        ])
        .arg("--motion")
        .arg(motion("walk"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{}\n{stdout}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("quality: inside the body"), "{stdout}");
    // The same template `drape garment make` writes: the cache's point count is its vertex count.
    let made = drape()
        .args(["garment", "make", "shorts", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(made.status.success());
    let (points, start, frames) = read_pc2_independently(&out);
    assert_eq!(points, obj_vertex_count(&dir.path().join("shorts.obj")));
    assert_eq!((start, frames.len()), (3.0, 8));
    assert!(frames.iter().flatten().flatten().all(|x| x.is_finite()));
    // Frames move (the body walks) but no vertex jumps more than 10 cm between frames.
    let step = |a: &Vec<[f32; 3]>, b: &Vec<[f32; 3]>| {
        a.iter()
            .zip(b)
            .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
            .fold(0.0f32, f32::max)
    };
    let steps: Vec<f32> = frames.windows(2).map(|w| step(&w[0], &w[1])).collect();
    assert!(
        steps.iter().all(|&s| s < 0.1) && steps.iter().any(|&s| s > 1e-3),
        "{steps:?}"
    );
    // The body went beside it, with the body's vertex count.
    let (body_points, _, body_frames) = read_pc2_independently(&dir.path().join("walk.body.pc2"));
    assert_eq!(body_frames.len(), 8);
    assert!(body_points > 10_000);
    // The formats crate's reader agrees with this one.
    let c = drape_read_back(&out);
    assert_eq!(c, frames);
}

fn drape_read_back(path: &Path) -> Vec<Vec<[f32; 3]>> {
    // The second reader: the crate's own, through the library the binary uses.
    drape_stages::formats::cache::read_pc2(path).unwrap().frames
}

#[test]
fn simulate_refuses_bad_arguments_and_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    for (garment, fabric, out, want) in [
        ("poncho", "cotton", "a.pc2", "unknown garment"),
        ("shorts", "tweed", "a.pc2", "unknown fabric"),
        ("shorts", "cotton", "a.abc", "unknown extension (expected .usdc"),
        ("shorts", "cotton", "a.png", "writes no .png"),
    ] {
        let run = drape()
            .args(["simulate", "--garment", garment, "--fabric", fabric, "--frames", "0..2"])
            .arg("--motion")
            .arg(motion("walk"))
            .arg("--out")
            .arg(dir.path().join(out))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains(want), "{stderr}");
    }
    // A preview that is not a PNG is refused before anything is written.
    let run = drape()
        .args(["simulate", "--garment", "shorts", "--frames", "0..2"])
        .arg("--motion")
        .arg(motion("walk"))
        .arg("--out")
        .arg(dir.path().join("a.pc2"))
        .arg("--preview")
        .arg(dir.path().join("a.jpg"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("a preview is a .png"), "{stderr}");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "a failed run left files"
    );
}

#[test]
fn simulate_draws_a_preview_sheet_of_the_draped_frames() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("walk.png");
    let run = drape()
        .args([
            "simulate",
            "--garment",
            "dress",
            "--frames",
            "0..5",
            "--preview-frames",
            "3",
            "-q",
        ])
        .arg("--motion")
        .arg(motion("walk"))
        .arg("--out")
        .arg(dir.path().join("walk.pc2"))
        .arg("--preview")
        .arg(&png)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let img = drape_stages::formats::image::png::read_rgb8(&png).unwrap();
    let (w, h) = (img.width, img.height);
    // Three frames across, a front and a side row of square tiles.
    assert!((w as f32 / h as f32 - 1.5).abs() < 0.02, "{w}×{h}");
    // Both meshes are drawn, each over a good part of the sheet (a dress covers about as much of a
    // tile as the body does): the garment's warm orange and the body's blue (shaded, so by hue).
    let (mut warm, mut blue) = (0usize, 0usize);
    for p in img.rgb.chunks_exact(3) {
        let [r, g, b] = [p[0], p[1], p[2]].map(i32::from);
        if r > g + 40 && g > b {
            warm += 1;
        } else if b > r + 30 {
            blue += 1;
        }
    }
    let n = w * h;
    assert!(warm > n / 50 && blue > n / 50, "warm {warm}, blue {blue} of {n} pixels");
    // No temporary file is left beside it.
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["walk.pc2", "walk.png"]);
}

#[test]
fn simulate_writes_usd_with_the_body() {
    let dir = tempfile::tempdir().unwrap();
    let sim = |out: &Path| {
        let run = drape()
            .args([
                "simulate",
                "--garment",
                "shorts",
                "--frames",
                "0..4",
                "--with-body",
                "-q",
            ])
            .arg("--motion")
            .arg(motion("kick"))
            .arg("--out")
            .arg(out)
            .output()
            .unwrap();
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    };
    let (usd, pc2) = (dir.path().join("kick.usda"), dir.path().join("kick.pc2"));
    sim(&usd);
    sim(&pc2);
    let text = std::fs::read_to_string(&usd).unwrap();
    for want in [
        "def Mesh \"garment\"",
        "def Mesh \"body\"",
        "framesPerSecond",
        "primvars:st",
        "string draped_with = \"simulation (cotton)\"",
    ] {
        assert!(text.contains(want), "{want} missing from the USD layer");
    }
    // The simulation is deterministic: the USD holds the PC2's points, and velocities that are their
    // central difference × fps on both meshes (usd-core; the script fails otherwise).
    let report = common::validator(
        "drape_outputs_check.py",
        &[
            &pc2,
            &"4",
            &"--usd",
            &usd,
            &"--body-pc2",
            &dir.path().join("kick.body.pc2"),
            &"--expect-fps",
            &"30",
        ],
    );
    for k in [
        "usd_garment_velocity_max_error",
        "usd_body_velocity_max_error",
        "\"usd_validation_errors\": 0",
    ] {
        assert!(report.contains(k), "{report}");
    }
}

#[test]
fn dataset_is_indexed_resumable_and_lists_failures() {
    let dir = tempfile::tempdir().unwrap();
    let motions = dir.path().join("motions");
    std::fs::create_dir_all(&motions).unwrap();
    // A short clip (the first 4 frames of walk) and a broken one.
    let walk = std::fs::read_to_string(motion("walk")).unwrap();
    let v: serde_json_lite::Value = serde_json_lite::parse(&walk);
    std::fs::write(motions.join("short.txt"), v.truncate_frames(4)).unwrap();
    std::fs::write(motions.join("broken.txt"), "{ not a motion").unwrap();
    let out = dir.path().join("set");
    let run = |extra: &[&str]| {
        drape()
            .args([
                "dataset",
                "simulate",
                "--garments",
                "shorts",
                "--fabric",
                "cotton,silk",
                "--jobs",
                "2",
            ])
            .args(extra)
            .arg("--motions")
            .arg(&motions)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap()
    };
    let first = run(&[]);
    let stderr = String::from_utf8_lossy(&first.stderr);
    assert_eq!(
        first.status.code(),
        Some(1),
        "the broken motion must fail the run: {stderr}"
    );
    assert!(stderr.contains("2 of 4 items failed"), "{stderr}");
    let index = std::fs::read_to_string(out.join("index.json")).unwrap();
    let count = |s: &str, pat: &str| s.matches(pat).count();
    assert_eq!(count(&index, "\"output\""), 2, "{index}");
    assert_eq!(count(&index, "\"error\""), 2, "{index}");
    for id in ["short__shorts__cotton", "short__shorts__silk"] {
        let (points, _, frames) = read_pc2_independently(&out.join(format!("items/{id}.pc2")));
        assert_eq!(frames.len(), 4);
        assert_eq!(points, obj_vertex_count(&out.join("garments/shorts.obj")));
    }
    // No temporaries left behind.
    let leftovers: Vec<_> = std::fs::read_dir(out.join("items"))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| {
            !e.file_name().to_string_lossy().ends_with(".pc2") && !e.file_name().to_string_lossy().ends_with(".json")
        })
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");

    // Resume: damage one item (a truncated cache), remove the broken motion; the good item is
    // skipped, the damaged one redone, and the run succeeds.
    std::fs::remove_file(motions.join("broken.txt")).unwrap();
    let damaged = out.join("items/short__shorts__silk.pc2");
    let bytes = std::fs::read(&damaged).unwrap();
    std::fs::write(&damaged, &bytes[..bytes.len() - 12]).unwrap();
    let second = run(&[]);
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(second.status.success(), "{stderr}");
    assert!(stderr.contains("short__shorts__cotton: complete, skipped"), "{stderr}");
    assert!(stderr.contains("short__shorts__silk: 4 frames"), "{stderr}");
    assert_eq!(std::fs::read(&damaged).unwrap().len(), bytes.len());
    let index = std::fs::read_to_string(out.join("index.json")).unwrap();
    assert_eq!(count(&index, "\"output\""), 2);
    assert_eq!(count(&index, "\"error\""), 0);
}

/// Just enough JSON handling to cut a DeepMimic clip short without a JSON dependency in the tests:
/// the clip is `{"Loop": ..., "Frames": [[...], [...], ...]}` with one frame per line.
mod serde_json_lite {
    pub struct Value(String);

    pub fn parse(s: &str) -> Value {
        Value(s.to_string())
    }

    impl Value {
        pub fn truncate_frames(&self, n: usize) -> String {
            let start = self.0.find("\"Frames\"").expect("a DeepMimic clip");
            let open = start + self.0[start..].find('[').unwrap();
            let mut depth = 0usize;
            let mut frames = 0usize;
            let mut end = open;
            for (i, c) in self.0[open..].char_indices() {
                match c {
                    '[' => depth += 1,
                    ']' => {
                        depth -= 1;
                        if depth == 1 {
                            frames += 1;
                            if frames == n {
                                end = open + i + 1;
                                break;
                            }
                        }
                    }
                    _ => {}
                }
            }
            format!("{}\n]\n}}\n", &self.0[..end])
        }
    }
}
