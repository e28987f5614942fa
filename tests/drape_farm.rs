//! Render-farm jobs end to end with the real tools: `drape farm openjd` bundles pass `openjd check`,
//! `openjd run` drapes them chunk by chunk and stitches them, and usd-core reads every stitched item
//! equal, bit for bit, to a single-process `drape run` of it; a failed chunk fails alone, its re-run
//! replaces only it, and the stitch refuses chunks that are missing, duplicated, overlapping or made
//! otherwise.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{drape, motion, ok, repo, tree, validator};

/// `openjd` from the test virtualenv (openjd-cli, tests/requirements.txt).
fn openjd() -> Command {
    Command::new(common::openjd())
}

fn text(o: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A job file `NAME.toml` in `dir`, its output folder `dir/out`.
fn job(dir: &Path, name: &str, head: &str, motions: &[(&str, &str, &str)]) -> PathBuf {
    let mut t = format!("out = \"out\"\nformats = [\"usdc\", \"pc2\"]\nwith_body = true\n{head}\n");
    for (m, n, frames) in motions {
        t.push_str(&format!(
            "\n[[motions]]\npath = \"{}\"\nname = \"{n}\"\nframes = \"{frames}\"\n",
            motion(m).display()
        ));
    }
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, t).unwrap();
    p
}

/// `drape farm openjd JOB --out BUNDLE --chunk-frames N`, then `openjd check` of its template.
fn bundle(job: &Path, bundle: &Path, chunk: usize, extra: &[&str]) -> PathBuf {
    ok(drape()
        .args(["farm", "openjd"])
        .arg(job)
        .arg("--out")
        .arg(bundle)
        .args(["--chunk-frames", &chunk.to_string()])
        .args(extra));
    for f in ["template.yaml", "parameter_values.yaml", "asset_references.yaml"] {
        assert!(bundle.join(f).is_file(), "no {f}");
    }
    let t = bundle.join("template.yaml");
    let out = ok(openjd().arg("check").arg(&t));
    assert!(text(&out).contains("passes validation"), "{}", text(&out));
    t
}

/// `openjd run TEMPLATE -p JobFile=.. -p OutDir=.. -p DrapeCommand=<this build> ARGS`.
fn openjd_run(template: &Path, job: &Path, out: &Path, args: &[&str]) -> Output {
    openjd()
        .arg("run")
        .arg(template)
        .arg("-p")
        .arg(format!("JobFile={}", job.display()))
        .arg("-p")
        .arg(format!("OutDir={}", out.display()))
        .arg("-p")
        .arg(format!("DrapeCommand={}", env!("CARGO_BIN_EXE_drape")))
        .args(args)
        .output()
        .unwrap()
}

/// Every file under `dir` with its bytes and modification time.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>, std::time::SystemTime)> {
    tree(dir)
        .into_iter()
        .map(|p| {
            let f = dir.join(&p);
            let t = std::fs::metadata(&f).unwrap().modified().unwrap();
            (p, std::fs::read(&f).unwrap(), t)
        })
        .collect()
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// Model mode (the shipped small model's latents): two items in six chunks through `openjd run`; each
/// stitched item equals a single `drape run` of its frames through usd-core bit for bit, its PC2 byte
/// for byte and its quality figures (the jitter across the chunk boundaries included) exactly; the
/// output folder is a complete `drape batch`; a second `openjd run` changes nothing.
#[test]
fn an_openjd_job_of_chunks_equals_single_runs_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let model = repo().join("samples/models/trained");
    let head = format!(
        "garments = [\"shorts\"]\nmodel = \"{}\"\n[report]\nmax_inside_pct = \"off\"\nmax_mean_strain_pct = \"off\"\nmax_jitter = \"off\"\n",
        model.display()
    );
    let items = [("walk", "walk", "0..20"), ("spin", "spin", "5..17")];
    let j = job(d, "farm", &head, &items);
    let t = bundle(&j, &d.join("bundle"), 6, &[]);
    let yaml = std::fs::read_to_string(&t).unwrap();
    assert!(
        yaml.contains("\"0..6\"") && yaml.contains("\"18..20\"") && yaml.contains("\"11..17\""),
        "{yaml}"
    );
    let out = d.join("out");
    let run = openjd_run(&t, &j, &out, &[]);
    assert!(run.status.success(), "{}", text(&run));
    assert!(text(&run).contains("Session ended successfully"), "{}", text(&run));
    for (m, name, frames) in items {
        let item = format!("{name}_shorts");
        let r = d.join(format!("single_{name}"));
        ok(drape()
            .args(["run", "--garment", "shorts", "--with-body", "--frames", frames])
            .arg("--model")
            .arg(&model)
            .arg("--motion")
            .arg(motion(m))
            .arg("--out")
            .arg(r.with_extension("usdc"))
            .arg("--out")
            .arg(r.with_extension("pc2"))
            .arg("--report")
            .arg(r.with_extension("json"))
            .args([
                "--max-inside-pct",
                "off",
                "--max-mean-strain-pct",
                "off",
                "--max-jitter",
                "off",
            ]));
        let (a, b) = frames.split_once("..").unwrap();
        let n = b.parse::<usize>().unwrap() - a.parse::<usize>().unwrap();
        let report = validator(
            "usd_compare.py",
            &[
                &r.with_extension("usdc"),
                &out.join(format!("{item}.usdc")),
                &"--frames",
                &n.to_string(),
            ],
        );
        assert!(report.contains("\"differences\": []"), "{report}");
        for (single, stitched) in [("pc2", format!("{item}.pc2")), ("body.pc2", format!("{item}.body.pc2"))] {
            assert!(
                std::fs::read(r.with_extension(single)).unwrap() == std::fs::read(out.join(&stitched)).unwrap(),
                "{stitched} differs from the single run's"
            );
        }
        // The figures, per frame and per shot, equal the single run's (the names differ).
        let shot = |p: &Path| {
            let mut s = json(p)["shots"][0].clone();
            s.as_object_mut().unwrap().remove("sequence");
            s
        };
        assert_eq!(
            shot(&r.with_extension("json")),
            shot(&out.join(format!("{item}.report.json")))
        );
        assert!(out.join(format!("{item}.done.json")).is_file());
    }
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["incomplete"], serde_json::json!([]));
    assert_eq!(summary["items"][0]["chunks"], 4);
    assert!(out.join("report.json").is_file());

    // The output folder is a complete batch of the job with the chunks as its clips.
    let mut batch = std::fs::read_to_string(&j).unwrap();
    batch.insert_str(0, "clip_frames = 6\n");
    let bj = d.join("batch.toml");
    std::fs::write(&bj, batch).unwrap();
    let b = ok(drape().arg("batch").arg(&bj));
    assert!(
        text(&b).contains("2 items, 2 complete from an earlier run, 0 to drape"),
        "{}",
        text(&b)
    );

    // A second run of the whole job is a no-op.
    let before = snapshot(&out);
    let again = openjd_run(&t, &j, &out, &[]);
    assert!(again.status.success(), "{}", text(&again));
    let log = text(&again);
    assert!(log.contains("complete from an earlier run, nothing to do"), "{log}");
    assert!(log.contains("complete from an earlier stitch"), "{log}");
    let after = snapshot(&out);
    let changed: Vec<_> = before
        .iter()
        .zip(&after)
        .filter(|(x, y)| x != y && !x.0.ends_with("summary.json") && !x.0.ends_with("report.json"))
        .map(|(x, _)| x.0.clone())
        .collect();
    assert!(changed.is_empty(), "re-run rewrote {changed:?}");

    // Many items: steps of at most N tasks, each stitch step after its own drape step.
    let t2 = bundle(&j, &d.join("bundle2"), 6, &["--max-tasks-per-step", "4"]);
    let yaml = std::fs::read_to_string(&t2).unwrap();
    assert!(
        yaml.contains("name: \"Drape-2\"") && yaml.contains("dependsOn: \"Drape-2\""),
        "{yaml}"
    );
}

/// A chunk that cannot be written fails alone and names itself; the stitch then names the missing
/// chunk and writes nothing; re-running the failed task replaces only its chunk, a finished task's
/// re-run is a no-op, a task killed mid-write leaves nothing under a final name, and the item then
/// stitches equal to a single run.
#[test]
fn a_failed_chunk_fails_alone_and_its_rerun_replaces_only_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let j = job(
        d,
        "fail",
        "garments = [\"t-shirt\"]\nbaseline = true\n",
        &[("walk", "walk", "0..18")],
    );
    let t = bundle(&j, &d.join("bundle"), 6, &[]);
    let out = d.join("out");
    let farm = out.join("walk_t-shirt.farm");
    std::fs::create_dir_all(farm.join("chunk_00001.pc2")).unwrap(); // a folder where its piece goes
    let task = |frames: &str| {
        openjd_run(
            &t,
            &j,
            &out,
            &[
                "--step",
                "Drape",
                "-tp",
                "Item=walk_t-shirt",
                "-tp",
                &format!("Frames={frames}"),
            ],
        )
    };
    let chunks = ["0..6", "6..12", "12..18"];
    for (k, frames) in chunks.iter().enumerate() {
        let r = task(frames);
        if k == 1 {
            assert!(!r.status.success(), "{}", text(&r));
            let log = text(&r);
            assert!(log.contains("chunk_00001.pc2") && log.contains("is a folder"), "{log}");
        } else {
            assert!(r.status.success(), "{}", text(&r));
        }
    }
    let stitch = openjd_run(&t, &j, &out, &["--step", "Stitch", "--no-run-dependencies"]);
    assert!(!stitch.status.success());
    assert!(
        text(&stitch).contains("1 of its 3 chunks are missing: 1 (frames 6..12)"),
        "{}",
        text(&stitch)
    );
    assert!(!out.join("walk_t-shirt.usdc").exists() && !out.join("walk_t-shirt.done.json").exists());

    std::fs::remove_dir(farm.join("chunk_00001.pc2")).unwrap();
    let others = |s: &[(PathBuf, Vec<u8>, std::time::SystemTime)]| -> Vec<(PathBuf, Vec<u8>, std::time::SystemTime)> {
        s.iter()
            .filter(|f| !f.0.to_string_lossy().contains("chunk_00001"))
            .cloned()
            .collect()
    };
    let before = snapshot(&out);
    assert!(task("6..12").status.success());
    let r = task("0..6");
    assert!(
        text(&r).contains("complete from an earlier run, nothing to do"),
        "{}",
        text(&r)
    );
    assert_eq!(
        others(&snapshot(&out)),
        others(&before),
        "a re-run touched another chunk"
    );

    // Killed with SIGKILL while it drapes: no record, no partial file under a final name.
    std::fs::remove_file(farm.join("chunk_00002.json")).unwrap();
    let mut child = drape()
        .arg("chunk")
        .arg(&j)
        .args([
            "--item",
            "walk_t-shirt",
            "--frames",
            "12..18",
            "--chunk-frames",
            "6",
            "--out",
        ])
        .arg(&out)
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(60));
    child.kill().unwrap();
    child.wait().unwrap();
    let stitch = || {
        drape()
            .arg("stitch")
            .arg(&j)
            .args(["--chunk-frames", "6", "--out"])
            .arg(&out)
            .output()
            .unwrap()
    };
    let s = stitch();
    if farm.join("chunk_00002.json").exists() {
        assert!(s.status.success(), "the task finished before the kill: {}", text(&s));
    } else {
        assert!(!s.status.success(), "stitched without chunk 2's record");
        assert!(text(&s).contains("missing: 2 (frames 12..18)"), "{}", text(&s));
        let r = task("12..18");
        assert!(r.status.success(), "{}", text(&r));
        let s = stitch();
        assert!(s.status.success(), "{}", text(&s));
    }
    // The killed task's temporaries are gone with the stitch; the item is the single run's.
    let hidden: Vec<PathBuf> = tree(&out)
        .into_iter()
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with('.'))
        .collect();
    assert!(hidden.is_empty(), "left behind: {hidden:?}");
    let single = d.join("single.usdc");
    ok(drape()
        .args([
            "run",
            "--garment",
            "t-shirt",
            "--baseline",
            "--with-body",
            "--frames",
            "0..18",
        ])
        .arg("--motion")
        .arg(motion("walk"))
        .arg("--out")
        .arg(&single));
    let report = validator(
        "usd_compare.py",
        &[&single, &out.join("walk_t-shirt.usdc"), &"--frames", &"18"],
    );
    assert!(report.contains("\"differences\": []"), "{report}");
}

/// The stitch refuses an item whose chunks are missing, duplicated, overlapping, stale, made with
/// other settings, another frame rate or topology, or changed since written: exit status 1 naming the
/// item, the chunk and the field, and no file of the item written. Put right, it stitches, and a
/// second stitch does nothing.
#[test]
fn the_stitch_refuses_bad_chunks_and_is_idempotent() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let j = job(
        d,
        "st",
        "garments = [\"t-shirt\"]\nbaseline = true\n",
        &[("run", "run", "0..12")],
    );
    let out = d.join("out");
    for frames in ["0..4", "4..8", "8..12"] {
        ok(drape()
            .arg("chunk")
            .arg(&j)
            .args(["--item", "run_t-shirt", "--frames", frames, "--chunk-frames", "4"]));
    }
    // A task for frames that are not one of the item's chunks is refused before it drapes.
    let bad = drape()
        .arg("chunk")
        .arg(&j)
        .args(["--item", "run_t-shirt", "--frames", "2..6", "--chunk-frames", "4"])
        .output()
        .unwrap();
    common::refused(&bad, &["run_t-shirt", "--frames 2..6", "0..4, 4..8, 8..12"]);
    let farm = out.join("run_t-shirt.farm");
    let rec = |k: usize| farm.join(format!("chunk_{k:05}.json"));
    let stitch = || {
        drape()
            .arg("stitch")
            .arg(&j)
            .args(["--chunk-frames", "4"])
            .output()
            .unwrap()
    };
    let edit = |k: usize, f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = json(&rec(k));
        f(&mut v);
        std::fs::write(rec(k), serde_json::to_string(&v).unwrap()).unwrap();
    };
    let backup: Vec<Vec<u8>> = (0..3).map(|k| std::fs::read(rec(k)).unwrap()).collect();
    let restore = || {
        for (k, b) in backup.iter().enumerate() {
            std::fs::write(rec(k), b).unwrap();
        }
        let _ = std::fs::remove_file(rec(5));
    };
    let clip2 = out.join("run_t-shirt.clips/chunk_00002.usdc");
    let clip_bytes = std::fs::read(&clip2).unwrap();
    type Break<'a> = (&'a str, Box<dyn Fn() + 'a>, &'a [&'a str]);
    let cases: Vec<Break<'_>> = vec![
        (
            "missing",
            Box::new(|| std::fs::remove_file(rec(1)).unwrap()),
            &["chunks are missing: 1 (frames 4..8)"],
        ),
        (
            "duplicated",
            Box::new(|| std::fs::copy(rec(0), rec(1)).map(|_| ()).unwrap()),
            &["chunk 0 (frames 0..4)", "under chunk 1's name", "duplicated"],
        ),
        (
            "overlapping",
            Box::new(|| edit(1, &|v| v["frames"] = serde_json::json!([2, 6]))),
            &["chunk 1 (frames 2..6)", "overlaps the item's chunk 1 (frames 4..8)"],
        ),
        (
            "stale",
            Box::new(|| {
                std::fs::copy(rec(2), rec(5)).unwrap();
                edit(5, &|v| v["chunk"] = serde_json::json!(5))
            }),
            &["chunk 5", "a stale chunk"],
        ),
        (
            "settings",
            Box::new(|| edit(2, &|v| v["fingerprint"] = serde_json::json!("0000000000000000"))),
            &["chunk 2 (frames 8..12)", "other settings", "fingerprint"],
        ),
        (
            "frame rate",
            Box::new(|| edit(0, &|v| v["fps"] = serde_json::json!(24.0))),
            &["chunk 0", "frame rate 24 fps"],
        ),
        (
            "topology",
            Box::new(|| edit(1, &|v| v["topology"] = serde_json::json!("ffff"))),
            &["chunk 1", "topology"],
        ),
        (
            "changed file",
            Box::new(|| {
                let mut b = clip_bytes.clone();
                let n = b.len();
                b[n / 2] ^= 1;
                std::fs::write(&clip2, b).unwrap()
            }),
            &["chunk 2", "chunk_00002.usdc changed since its task wrote it"],
        ),
    ];
    for (what, break_it, needles) in &cases {
        break_it();
        let o = stitch();
        let mut want = vec!["run_t-shirt"];
        want.extend(needles.iter());
        common::refused(&o, &want);
        assert!(
            !out.join("run_t-shirt.usdc").exists() && !out.join("run_t-shirt.done.json").exists(),
            "{what}: the refused stitch wrote the item"
        );
        restore();
        std::fs::write(&clip2, &clip_bytes).unwrap();
    }
    let o = stitch();
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("run_t-shirt: stitched 12 frames"), "{}", text(&o));
    let before = snapshot(&out);
    let o = stitch();
    assert!(text(&o).contains("complete from an earlier stitch"), "{}", text(&o));
    let same = |s: Vec<(PathBuf, Vec<u8>, std::time::SystemTime)>| -> Vec<_> {
        s.into_iter().filter(|f| !f.0.ends_with("summary.json")).collect()
    };
    assert_eq!(same(snapshot(&out)), same(before), "a second stitch rewrote files");
}

/// A `drape dataset simulate` job as a farm job: one task per item after the garments, then the index;
/// the items equal a single-process `drape dataset simulate` byte for byte.
#[test]
fn a_simulation_job_runs_one_task_per_item() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let motions = d.join("motions");
    std::fs::create_dir_all(&motions).unwrap();
    for m in ["run", "walk"] {
        std::fs::copy(motion(m), motions.join(format!("humanoid3d_{m}.txt"))).unwrap();
    }
    let j = d.join("sim.toml");
    std::fs::write(
        &j,
        "[simulate]\nmotions = \"motions\"\ngarments = [\"shorts\"]\nout = \"data\"\n",
    )
    .unwrap();
    let t = bundle(&j, &d.join("bundle"), 1, &[]);
    let yaml = std::fs::read_to_string(&t).unwrap();
    for item in ["humanoid3d_run__shorts__cotton", "humanoid3d_walk__shorts__cotton"] {
        assert!(yaml.contains(item), "{yaml}");
    }
    let run = openjd()
        .arg("run")
        .arg(&t)
        .arg("-p")
        .arg(format!("JobFile={}", j.display()))
        .arg("-p")
        .arg(format!("OutDir={}", d.join("data").display()))
        .arg("-p")
        .arg(format!("Motions={}", motions.display()))
        .arg("-p")
        .arg(format!("DrapeCommand={}", env!("CARGO_BIN_EXE_drape")))
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", text(&run));
    ok(drape()
        .args(["dataset", "simulate", "--garments", "shorts", "--motions"])
        .arg(&motions)
        .arg("--out")
        .arg(d.join("single")));
    let index = json(&d.join("data/index.json"));
    assert_eq!(index["items"].as_array().unwrap().len(), 2, "{index}");
    for item in ["humanoid3d_run__shorts__cotton", "humanoid3d_walk__shorts__cotton"] {
        let p = format!("items/{item}.pc2");
        assert!(
            std::fs::read(d.join("data").join(&p)).unwrap() == std::fs::read(d.join("single").join(&p)).unwrap(),
            "{p} differs from the single-process data set's"
        );
    }
}
