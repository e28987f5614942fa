//! End to end on tiny data: `drape dataset simulate` → `drape dataset build` → `drape train` (and
//! `--resume`) → `drape eval`, with a short clip for each side of the split.
//!
//! What can fail here: the canonical-space round trip of the build (its residual), the split by
//! motion, the build's resume, a resumed training run that does not end at the uninterrupted run's
//! weights (checked through the drapes both make, byte for byte), and the evaluator's V2V of the
//! baseline against an independent computation from the PC2 files.

mod common;

use drape_stages::training_set::{Split, TrainingSet};
use std::path::Path;

use common::{drape, motion, ok, read_pc2, refused, v2v_mm};

/// The first `n` frames of a DeepMimic clip, as a clip of its own.
fn short_clip(src: &Path, n: usize, out: &Path) {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(src).unwrap()).unwrap();
    let frames: Vec<serde_json::Value> = v["Frames"].as_array().unwrap()[..n].to_vec();
    let clip = serde_json::json!({"Loop": "none", "Frames": frames});
    std::fs::write(out, serde_json::to_vec(&clip).unwrap()).unwrap();
}

fn stdout(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn build_train_resume_and_evaluate_on_tiny_data() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let motions = d.join("motions");
    std::fs::create_dir_all(&motions).unwrap();
    short_clip(&motion("walk"), 6, &motions.join("walk6.txt"));
    short_clip(&motion("run"), 5, &motions.join("run5.txt"));
    let sim = d.join("sim");
    ok(drape()
        .args(["--quiet", "dataset", "simulate", "--garments", "t-shirt", "--motions"])
        .arg(&motions)
        .arg("--out")
        .arg(&sim));

    // A validation motion that is not in the data set is refused, naming the ones that are.
    let data = d.join("data");
    let bad = drape()
        .args(["dataset", "build", "--val", "walk7", "--sim"])
        .arg(&sim)
        .arg("--out")
        .arg(&data)
        .output()
        .unwrap();
    refused(&bad, &["walk7", "run5"]);

    let built = ok(drape()
        .args(["dataset", "build", "--val", "run5", "--sim"])
        .arg(&sim)
        .arg("--out")
        .arg(&data));
    assert!(
        stdout(&built).contains("6 training frames, 5 validation frames"),
        "{}",
        stdout(&built)
    );
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("index.json")).unwrap()).unwrap();
    assert_eq!(index["atlas"], serde_json::json!([256, 128]));
    assert_eq!(index["target"], "template_offset");
    for item in index["items"].as_array().unwrap() {
        let split = if item["motion"] == "run5" { "val" } else { "train" };
        assert_eq!(item["split"], split, "{item}");
        // Unposing is exact up to float rounding, and float16 costs well under 0.1 mm.
        assert!(item["unpose_residual_mm"].as_f64().unwrap() < 0.01, "{item}");
        assert!(item["f16_error_mm"].as_f64().unwrap() < 0.1, "{item}");
    }
    // The contact planes: the simulated cloth (the target) sits outside the posed body, so behind
    // its planes at almost no pixel (the simulator's own inside share is about 0.1 %) and mostly
    // near its 4 mm thickness; a plane taken from the rest body instead of the posed one puts 13-26 %
    // of the pixels behind it on real clips.
    for split in [Split::Train, Split::Val] {
        let set = TrainingSet::open(&data, split).unwrap();
        let b = set.batch(&(0..set.len()).collect::<Vec<_>>());
        let hw = b.hw[0] * b.hw[1];
        let (mut pixels, mut reached, mut behind, mut near) = (0usize, 0usize, 0usize, 0usize);
        for k in 0..b.batch {
            for p in 0..hw {
                if b.mask[k * hw + p] < 0.5 {
                    continue;
                }
                pixels += 1;
                let at = |v: &[f32], c: usize| v[(k * 3 + c) * hw + p];
                let n2: f32 = (0..3).map(|c| at(&b.contact_normal, c).powi(2)).sum();
                if n2 < 1e-4 {
                    continue;
                }
                reached += 1;
                let gap: f32 = (0..3)
                    .map(|c| {
                        (at(&b.template, c) + at(&b.target, c) - at(&b.contact_point, c)) * at(&b.contact_normal, c)
                    })
                    .sum();
                behind += (gap < 0.0) as usize;
                near += (gap < 0.006) as usize;
            }
        }
        let pct = |n: usize| 100.0 * n as f64 / reached as f64;
        println!(
            "{split:?}: {reached} of {pixels} pixels reach the body, {:.2} % behind, {:.1} % within 6 mm",
            pct(behind),
            pct(near)
        );
        // The regular t-shirt hangs up to several cm off the body at the hem, past the 5 cm the
        // contact search reaches (no constraint there, rightly): measured 87 % of the pixels reach it
        // (the skin-tight template: over 90 %).
        assert!(reached as f64 > 0.8 * pixels as f64, "{reached} of {pixels}");
        assert!(pct(behind) < 1.0, "{:.2} %", pct(behind));
        assert!(pct(near) > 5.0, "{:.1} %: no cloth near the body", pct(near));
    }
    // A second build finds every item complete.
    let again = ok(drape()
        .args(["dataset", "build", "--val", "run5", "--sim"])
        .arg(&sim)
        .arg("--out")
        .arg(&data));
    assert_eq!(
        stderr(&again).matches("complete, skipped").count(),
        2,
        "{}",
        stderr(&again)
    );

    // The motion cues: one file per item, a frame of CUES numbers each; the first frame of a clip
    // has the body at rest before it (no velocity, no spin), so it feels plain gravity (unit length
    // in units of g). A set built before the cues gets them, and only them, from a second build.
    let cues_of = |id: &str| std::fs::read(data.join(format!("items/{id}.cues"))).unwrap();
    let walk_id = index["items"]
        .as_array()
        .unwrap()
        .iter()
        .find(|i| i["motion"] == "walk6")
        .unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let cues = cues_of(&walk_id);
    let n = drape_stages::body::motion_cues::CUES;
    assert_eq!(cues.len(), 6 * n * 4);
    let first: Vec<f32> = cues[..n * 4]
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
        .collect();
    let g = (first[0].powi(2) + first[1].powi(2) + first[2].powi(2)).sqrt();
    assert!((g - 1.0).abs() < 1e-4, "frame 0 effective gravity {g} g: {first:?}");
    assert!(
        first[3..6].iter().chain(&first[n - 3..]).all(|v| v.abs() < 1e-6),
        "{first:?}"
    );
    let img = std::fs::metadata(data.join(format!("items/{walk_id}.img")))
        .unwrap()
        .modified()
        .unwrap();
    std::fs::remove_file(data.join(format!("items/{walk_id}.cues"))).unwrap();
    let set = TrainingSet::open(&data, Split::Train).unwrap();
    assert!(!set.has_cues && set.batch(&[0]).motion.is_empty());
    // A model that reads cues is refused such a set, with what to do.
    let no_cues = drape()
        .args([
            "--quiet",
            "train",
            "--config",
            "small",
            "--levels",
            "1",
            "--steps",
            "1",
            "--motion-cues",
        ])
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(d.join("no-cues"))
        .output()
        .unwrap();
    refused(&no_cues, &["motion cues", "drape dataset build"]);
    ok(drape()
        .args(["--quiet", "dataset", "build", "--val", "run5", "--sim"])
        .arg(&sim)
        .arg("--out")
        .arg(&data));
    assert_eq!(cues_of(&walk_id), cues, "the rebuilt cues differ");
    let img_after = std::fs::metadata(data.join(format!("items/{walk_id}.img")))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(img, img_after, "the images were rebuilt for the cues");
    let set = TrainingSet::open(&data, Split::Train).unwrap();
    assert!(set.has_cues);
    assert_eq!(set.batch(&[0, 1]).motion.len(), 2 * n);
    // Cues of another definition (the index records its version) are none, and a build remakes
    // them even where their size is right: here every file of the right size holds garbage and the
    // index says version 0.
    let index_path = data.join("index.json");
    let mut index: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&index_path).unwrap()).unwrap();
    assert_eq!(index["cues_version"], drape_stages::body::motion_cues::CUES_VERSION);
    index["cues_version"] = 0.into();
    std::fs::write(&index_path, index.to_string()).unwrap();
    std::fs::write(data.join(format!("items/{walk_id}.cues")), vec![0x7f; cues.len()]).unwrap();
    assert!(
        !TrainingSet::open(&data, Split::Train).unwrap().has_cues,
        "version 0 cues were read"
    );
    ok(drape()
        .args(["--quiet", "dataset", "build", "--val", "run5", "--sim"])
        .arg(&sim)
        .arg("--out")
        .arg(&data));
    assert_eq!(cues_of(&walk_id), cues, "the cues of another version were kept");
    assert!(TrainingSet::open(&data, Split::Train).unwrap().has_cues);

    // Four steps straight, and two + a resume to four: the same weights.
    let train = |out: &Path, steps: &str, resume: bool| {
        let mut c = drape();
        c.args([
            "train",
            "--config",
            "small",
            "--batch",
            "2",
            "--val-frames",
            "2",
            "--steps",
            steps,
        ])
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(out);
        if resume {
            c.arg("--resume");
        }
        ok(&mut c)
    };
    let (a, b) = (d.join("a"), d.join("b"));
    let run_a = train(&a, "4", false);
    assert!(stdout(&run_a).contains("4 steps"), "{}", stdout(&run_a));
    train(&b, "2", false);
    // Without --resume an existing run is not overwritten.
    let clash = drape()
        .args(["train", "--steps", "4", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(&b)
        .output()
        .unwrap();
    refused(&clash, &["--resume"]);
    train(&b, "4", true);
    for f in [
        "checkpoint/config.json",
        "checkpoint/trainer.json",
        "best/levels.2.bpk",
        "loss.png",
    ] {
        assert!(a.join(f).is_file(), "{f}");
    }
    let log_a = std::fs::read_to_string(a.join("log.jsonl")).unwrap();
    let log_b = std::fs::read_to_string(b.join("log.jsonl")).unwrap();
    let steps = |l: &str| l.lines().filter(|x| x.contains("\"kind\":\"step\"")).count();
    assert_eq!((steps(&log_a), steps(&log_b)), (4, 4));
    let drape_with = |model: &Path, out: &Path| {
        ok(drape()
            .args([
                "--quiet",
                "run",
                "--garment",
                "t-shirt",
                "--frames",
                "0..3",
                "--no-push-out",
                "--model",
            ])
            .arg(model)
            .arg("--motion")
            .arg(motions.join("run5.txt"))
            .arg("--out")
            .arg(out));
        std::fs::read(out).unwrap()
    };
    let pa = drape_with(&a.join("checkpoint"), &d.join("a.pc2"));
    let pb = drape_with(&b.join("checkpoint"), &d.join("b.pc2"));
    assert!(pa == pb, "the resumed run's drape differs from the uninterrupted run's");
    let baseline = {
        ok(drape()
            .args([
                "--quiet",
                "run",
                "--garment",
                "t-shirt",
                "--frames",
                "0..3",
                "--baseline",
                "--motion",
            ])
            .arg(motions.join("run5.txt"))
            .arg("--out")
            .arg(d.join("base.pc2")));
        std::fs::read(d.join("base.pc2")).unwrap()
    };
    assert!(pa != baseline, "four steps of training changed nothing");

    // The paper's incremental phases: level 0 alone is a one-level pyramid (no finer level's
    // weights) that drapes as it is; the whole pyramid then starts from it.
    let coarse = d.join("coarse");
    let phase = |out: &Path, extra: &[&str]| {
        let mut c = drape();
        c.args(["--quiet", "train", "--batch", "2", "--val-frames", "2"])
            .args(extra)
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(out);
        c.output().unwrap()
    };
    assert!(
        phase(&coarse, &["--config", "small", "--levels", "1", "--steps", "3"])
            .status
            .success()
    );
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(coarse.join("best/config.json")).unwrap()).unwrap();
    assert_eq!(cfg["levels"].as_array().unwrap().len(), 1, "{cfg}");
    assert!(!coarse.join("best/levels.1.bpk").exists());
    let pc = drape_with(&coarse.join("best"), &d.join("coarse.pc2"));
    assert!(pc != baseline, "the level-0 model drapes as the baseline");
    // A model that reads motion cues, from the level-0 one: saved with its cue embedding, and
    // `drape run` makes the cues of every frame (the model refuses a frame without them).
    let cued = d.join("cued");
    let init = coarse.join("best");
    let mut args = vec![
        "--config",
        "small",
        "--levels",
        "1",
        "--steps",
        "2",
        "--motion-cues",
        "--init",
    ];
    args.push(init.to_str().unwrap());
    assert!(phase(&cued, &args).status.success());
    assert!(cued.join("best/motion.bpk").is_file());
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cued.join("best/config.json")).unwrap()).unwrap();
    assert_eq!(cfg["motion"]["cues"], n, "{cfg}");
    let pq = drape_with(&cued.join("best"), &d.join("cued.pc2"));
    assert!(pq != pc && pq != baseline, "two steps with cues changed nothing");
    // It records the cues' definition; one of another version is refused, saying so.
    assert_eq!(
        cfg["motion"]["version"],
        drape_stages::body::motion_cues::CUES_VERSION,
        "{cfg}"
    );
    // (Its motion part records its config too: both say 99, as a model trained so would.)
    let part_path = cued.join("best/motion.json");
    let part: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&part_path).unwrap()).unwrap();
    let mut other = cfg.clone();
    other["motion"]["version"] = 99.into();
    std::fs::write(cued.join("best/config.json"), other.to_string()).unwrap();
    std::fs::write(&part_path, other["motion"].to_string()).unwrap();
    let refused_run = drape()
        .args(["--quiet", "run", "--garment", "t-shirt", "--frames", "0..3", "--model"])
        .arg(cued.join("best"))
        .arg("--motion")
        .arg(motions.join("run5.txt"))
        .arg("--out")
        .arg(d.join("other-cues.pc2"))
        .output()
        .unwrap();
    refused(&refused_run, &["definition version 99", "cued/best"]);
    std::fs::write(cued.join("best/config.json"), cfg.to_string()).unwrap();
    std::fs::write(&part_path, part.to_string()).unwrap();
    // Shipped weights drape only the garments their card lists: a working directory whose
    // samples/models/trained/body/ is this checkpoint, with a card for trousers only, drapes the
    // t-shirt as the baseline and says why; with a card for the t-shirt, with the model.
    let farm = d.join("farm");
    let shipped = farm.join("samples/models/trained/body");
    std::fs::create_dir_all(&shipped).unwrap();
    for e in std::fs::read_dir(coarse.join("best")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), shipped.join(e.file_name())).unwrap();
    }
    // (`baseline` above was made with the push-out, `pc` without: each run here matches its reference.)
    let shipped_run_of = |garments: &[&str], garment: &str, push_out: bool| {
        let card = serde_json::json!({
            "config": "small-L1", "steps": 3, "garments": garments, "val_motions": ["run5"],
            "val_v2v_mm": 1.0, "baseline_v2v_mm": 2.0
        });
        std::fs::write(shipped.join("card.json"), card.to_string()).unwrap();
        let out = farm.join("shirt.pc2");
        let run = ok(drape()
            .current_dir(&farm)
            .args(["run", "--garment", garment, "--frames", "0..3"])
            .args(if push_out { &[][..] } else { &["--no-push-out"][..] })
            .arg("--motion")
            .arg(motions.join("run5.txt"))
            .arg("--out")
            .arg(&out));
        (stdout(&run), std::fs::read(&out).unwrap())
    };
    let shipped_run = |garments: &[&str], push_out: bool| shipped_run_of(garments, "t-shirt", push_out);
    let (said, bytes) = shipped_run(&["trousers"], true);
    assert!(
        said.contains("draped with the baseline") && said.contains("validated for trousers only"),
        "{said}"
    );
    assert!(
        bytes == baseline,
        "a garment off the card must drape exactly the baseline"
    );
    let (said, bytes) = shipped_run(&["t-shirt", "trousers"], false);
    assert!(
        said.contains("draped with the model samples/models/trained/body"),
        "{said}"
    );
    assert!(bytes == pc, "a garment on the card drapes with the shipped model");
    // The card names a fit too: `t-shirt` is the regular one, a loose t-shirt was not trained on.
    let (said, _) = shipped_run_of(&["t-shirt"], "t-shirt:loose", false);
    assert!(
        said.contains("draped with the baseline") && said.contains("validated for t-shirt only"),
        "{said}"
    );
    let whole = d.join("whole");
    let mut init = vec!["--config", "small", "--steps", "1", "--init"];
    let coarse_ckpt = coarse.join("checkpoint").to_string_lossy().into_owned();
    init.push(&coarse_ckpt);
    let extended = phase(&whole, &init);
    assert!(extended.status.success(), "{}", stderr(&extended));
    assert!(whole.join("best/levels.2.bpk").is_file());
    let too_many = phase(&d.join("four"), &["--config", "small", "--levels", "4", "--steps", "1"]);
    refused(&too_many, &["has 3 levels"]);
    // --skip-motions: a stem that is not in the set is named; skipping the only training motion
    // leaves nothing to train on (the filter is applied, not ignored).
    let typo = phase(&d.join("typo"), &["--steps", "1", "--skip-motions", "walk7"]);
    refused(&typo, &["no motion to skip: walk7", "walk6"]);
    let shirtless = phase(&d.join("shirtless"), &["--steps", "1", "--garments", "trousers"]);
    refused(&shirtless, &["no garment trousers", "t-shirt"]);
    let named = phase(
        &d.join("named"),
        &[
            "--steps",
            "1",
            "--garments",
            "t-shirt",
            "--adam-epsilon",
            "1e-5",
            "--collision",
            "10",
            "--collision-mm",
            "30",
        ],
    );
    assert!(named.status.success(), "{}", stderr(&named));
    // The run's settings keep what it was given (a resume must match them); the default ε is 1e-8.
    let settings = |run: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join(run).join("checkpoint/trainer.json")).unwrap()).unwrap()
    };
    assert_eq!(settings("named")["config"]["adam_epsilon"].as_f64(), Some(1e-5));
    assert_eq!(settings("named")["config"]["garments"], serde_json::json!(["t-shirt"]));
    assert_eq!(settings("coarse")["config"]["adam_epsilon"].as_f64(), Some(1e-8));
    assert_eq!(settings("named")["config"]["collision"].as_f64(), Some(10.0));
    assert_eq!(settings("named")["config"]["collision_eps"].as_f64(), Some(0.03));
    assert_eq!(settings("coarse")["config"]["collision"].as_f64(), Some(0.0));
    // With a 30 mm margin every skin-tight pixel costs: the term is in the step's losses, and the
    // validation reports the inside share beside the template's.
    let log = std::fs::read_to_string(d.join("named/log.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = log.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let step = lines.iter().find(|l| l["kind"] == "step").unwrap();
    assert!(step["collision"].as_f64().unwrap() > 0.0, "{step}");
    let val = lines.iter().find(|l| l["kind"] == "val").unwrap();
    for k in ["inside_pct", "baseline_inside_pct"] {
        assert!((0.0..=100.0).contains(&val[k].as_f64().unwrap()), "{val}");
    }
    let negative = phase(&d.join("negative"), &["--steps", "1", "--collision=-1"]);
    refused(&negative, &["--collision must be 0 or a positive"]);
    let zero = phase(&d.join("zero"), &["--steps", "1", "--adam-epsilon", "0"]);
    refused(&zero, &["--adam-epsilon must be a positive"]);
    let empty = phase(&d.join("empty"), &["--steps", "1", "--skip-motions", "walk6"]);
    refused(&empty, &["no Train frames"]);
    // A checkpoint whose levels are not the config's first ones is refused before any step.
    let other = phase(
        &d.join("other"),
        &["--config", "paper", "--steps", "1", "--init", &coarse_ckpt],
    );
    refused(&other, &["neither --config"]);

    // The evaluator's baseline V2V against one computed here from the PC2 files.
    let report = d.join("report");
    let keep = d.join("drapes");
    ok(drape()
        .args(["--quiet", "eval", "--baseline", "--data"])
        .arg(&data)
        .arg("--report")
        .arg(&report)
        .arg("--keep")
        .arg(&keep));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report.with_extension("json")).unwrap()).unwrap();
    let got = r["overall"]["v2v_mm"].as_f64().unwrap();
    let id = r["items"][0]["id"].as_str().unwrap().to_string();
    let pred = read_pc2(&keep.join(format!("{id}.pc2")));
    let simf = read_pc2(&sim.join(format!("items/{id}.pc2")));
    assert_eq!(pred.len(), 5);
    let want = v2v_mm(&pred, &simf);
    assert!(want > 1.0, "the simulated t-shirt is not the template ({want} mm)");
    assert!(
        (got - want).abs() < 1e-3 * want,
        "eval V2V {got} mm, computed {want} mm"
    );
    let md = std::fs::read_to_string(report.with_extension("md")).unwrap();
    assert!(md.contains("| **overall** |") && md.contains(&id), "{md}");
}
