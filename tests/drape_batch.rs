//! `drape batch` end to end: items fail on their own and leave nothing, complete items are skipped on a
//! re-run, and a batch killed mid-run resumes to byte-identical outputs.

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::{drape, motion, tree, validator};

fn job(dir: &Path, out: &str, motions: &[(&str, &str)], formats: &str) -> PathBuf {
    let mut text = format!(
        "out = \"{out}\"\nformats = [{formats}]\ngarments = [\"t-shirt\"]\nbaseline = true\nwith_body = true\n"
    );
    for (name, path) in motions {
        text.push_str(&format!(
            "\n[[motions]]\npath = \"{path}\"\nname = \"{name}\"\nframes = \"0..20\"\n"
        ));
    }
    let p = dir.join(format!("{out}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

fn m(name: &str) -> String {
    motion(name).display().to_string()
}

/// The output files (manifests excluded: they hold absolute paths) and their bytes.
fn outputs(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    tree(dir)
        .into_iter()
        .filter(|p| !p.to_string_lossy().ends_with(".done.json"))
        .map(|p| {
            let bytes = std::fs::read(dir.join(&p)).unwrap();
            (p, bytes)
        })
        .collect()
}

#[test]
fn a_bad_item_fails_alone_and_complete_items_are_skipped_on_rerun() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bad = d.join("bad.txt");
    std::fs::write(&bad, "not a motion").unwrap();
    let j = job(
        d,
        "out",
        &[
            ("walk", &m("walk")),
            ("bad", bad.to_str().unwrap()),
            ("spin", &m("spin")),
        ],
        "\"usda\", \"pc2\"",
    );
    let run = || drape().arg("batch").arg(&j).output().unwrap();
    let out = run();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    );
    assert_eq!(out.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(stderr.contains("1 of 3 items failed: bad_t-shirt"), "{stderr}");
    assert!(stdout.contains("bad_t-shirt") && stdout.contains("bad.txt"), "{stdout}");
    let files: Vec<String> = tree(&d.join("out")).iter().map(|p| p.display().to_string()).collect();
    let want = [
        "spin_t-shirt.body.pc2",
        "spin_t-shirt.done.json",
        "spin_t-shirt.pc2",
        "spin_t-shirt.usda",
        "walk_t-shirt.body.pc2",
        "walk_t-shirt.done.json",
        "walk_t-shirt.pc2",
        "walk_t-shirt.usda",
    ];
    assert_eq!(files, want, "the bad item left files, or a good one is missing");
    validator(
        "drape_outputs_check.py",
        &[
            &d.join("out/spin_t-shirt.pc2"),
            &"20",
            &"--usd",
            &d.join("out/spin_t-shirt.usda"),
            &"--body-pc2",
            &d.join("out/spin_t-shirt.body.pc2"),
        ],
    );
    let before = outputs(&d.join("out"));

    // Re-run: the two good items are complete; the bad one fails again.
    let out = run();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stdout.contains("3 items, 2 complete from an earlier run, 1 to drape"),
        "{stdout}"
    );
    assert_eq!(outputs(&d.join("out")), before);

    // A changed file is not trusted: that item runs again and is restored.
    let walk = d.join("out/walk_t-shirt.pc2");
    let mut bytes = std::fs::read(&walk).unwrap();
    let n = bytes.len();
    bytes[n - 1] ^= 0x40;
    std::fs::write(&walk, &bytes).unwrap();
    let out = run();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("1 complete from an earlier run, 2 to drape"),
        "{stdout}"
    );
    assert_eq!(outputs(&d.join("out")), before);
}

#[test]
fn a_killed_batch_resumes_to_the_same_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let motions = [
        ("walk", m("walk")),
        ("run", m("run")),
        ("kick", m("kick")),
        ("spin", m("spin")),
        ("jump", m("jump")),
    ];
    let motions: Vec<(&str, &str)> = motions.iter().map(|(a, b)| (*a, b.as_str())).collect();
    let formats = "\"usdc\", \"pc2\", \"glb\"";
    let whole = job(d, "whole", &motions, formats);
    let killed = job(d, "killed", &motions, formats);
    assert!(drape().arg("batch").arg(&whole).status().unwrap().success());

    // Kill (SIGKILL: no clean-up runs) once the first item is complete and before the last is.
    let mut child = drape().arg("batch").arg(&killed).spawn().unwrap();
    let out = d.join("killed");
    let t0 = Instant::now();
    let done = |o: &Path| {
        tree(o)
            .iter()
            .filter(|p| p.to_string_lossy().ends_with(".done.json"))
            .count()
    };
    while done(&out) < 1 {
        assert!(t0.elapsed() < Duration::from_secs(120), "no item completed");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let after_kill = done(&out);
    assert!(after_kill < motions.len(), "the batch finished before it was killed");

    let res = drape().arg("batch").arg(&killed).output().unwrap();
    let stdout = String::from_utf8_lossy(&res.stdout);
    assert!(
        res.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&res.stderr)
    );
    assert!(
        stdout.contains(&format!("{after_kill} complete from an earlier run")),
        "{stdout}"
    );
    let (a, b) = (outputs(&d.join("whole")), outputs(&out));
    assert_eq!(
        a.iter().map(|x| &x.0).collect::<Vec<_>>(),
        b.iter().map(|x| &x.0).collect::<Vec<_>>(),
        "different files (temporaries left?)"
    );
    for ((p, x), (_, y)) in a.iter().zip(&b) {
        assert!(x == y, "{} differs after resume", p.display());
    }
}

/// `[report]` in a job: a quality report per item, listed and hashed in its manifest, and one for the
/// job that judges every item against the job's thresholds, draped now or earlier; a failed verdict
/// exits 3 with the outputs complete, and a threshold changed afterwards re-judges without re-draping.
#[test]
fn a_job_report_judges_every_item_and_fails_with_status_3() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let write = |report: &str| {
        let p = d.join("rep.toml");
        std::fs::write(
            &p,
            format!(
                "out = \"rep\"\nformats = [\"pc2\"]\ngarments = [\"shorts\"]\nbaseline = true\n{report}\n\
                 [[motions]]\npath = \"{}\"\nname = \"walk\"\nframes = \"0..8\"\n\
                 [[motions]]\npath = \"{}\"\nname = \"kick\"\nframes = \"0..8\"\n",
                m("walk"),
                m("kick")
            ),
        )
        .unwrap();
        p
    };
    let json = |p: &Path| -> serde_json::Value { serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap() };
    // Strict: no drape has a mean strain under 0.5 %.
    let j = write("[report]\nmax_mean_strain_pct = 0.5\nmax_jitter = \"off\"\n");
    let out = drape().arg("batch").arg(&j).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("max_mean_strain_percent"), "{stderr}");
    let o = d.join("rep");
    for item in ["walk_shorts", "kick_shorts"] {
        assert!(o.join(format!("{item}.pc2")).is_file());
        let r = json(&o.join(format!("{item}.report.json")));
        assert_eq!(r["shots"][0]["sequence"], item);
        let manifest = std::fs::read_to_string(o.join(format!("{item}.done.json"))).unwrap();
        assert!(
            manifest.contains(&format!("{item}.report.json")),
            "the manifest lists the report"
        );
    }
    let r = json(&o.join("report.json"));
    assert_eq!(
        (r["pass"].as_bool(), r["shots"].as_array().unwrap().len()),
        (Some(false), 2)
    );
    let names: Vec<&str> = r["shots"][0]["checks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["max_inside_percent", "max_mean_strain_percent"]);
    // Thresholds loosened: nothing re-drapes (the report is no output setting), the job passes.
    let j = write("[report]\nmax_mean_strain_pct = \"off\"\n");
    let out = drape().arg("batch").arg(&j).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        stdout.contains("2 complete from an earlier run, 0 to drape"),
        "{stdout}"
    );
    let r = json(&o.join("report.json"));
    assert_eq!(r["pass"], true);
    assert_eq!(r["shots"][1]["sequence"], "kick_shorts");
    // A bad threshold names the field.
    let j = write("[report]\nmax_jitter = \"loose\"\n");
    let out = drape().arg("batch").arg(&j).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("loose"));
}
