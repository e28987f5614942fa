//! The shipped pyramid (samples/models/trained/) must beat the baseline, live: the project's simulator
//! drapes validation motions (never trained on), `drape run` drapes them with the shipped model and
//! with `--baseline`, and V2V against the simulation is computed here from the PC2 files. While no
//! model ships (none beats the template yet: notes/training.md), the main command must say that it
//! drapes the baseline.

mod common;
use common::{drape, motion, ok, read_pc2, repo, v2v_mm};
use drape_stages::body::default_body::default_body;
use drape_stages::post::inside_vertices;
use glam::Vec3;

/// The bars a shipped model must clear on a validation motion, per topology (the model folder):
/// the largest V2V as a share of the skinned template's, and the largest share of garment vertices
/// inside the body before the push-out (%, mean over the frames). Each sits above what was measured
/// live when the model shipped and below what a broken model gives (notes/training.md).
fn bars(topology: &str) -> (f64, f64) {
    match topology {
        // Body: measured 0.62 × (punch trousers) and 0.60 × (walk shorts), inside 0.85 / 0.17 % (run
        // Bb, session 22; U before it 0.64 / 0.64 ×, 0.87 / 0.23 %); the same model trained without
        // the collision term leaves 3.1-5.4 % inside.
        "body" => (0.8, 1.5),
        // Skirt: measured 0.68 × (walk skirt) and 0.68 × (punch dress), inside 0.40 / 1.54 % (run Kv,
        // session 21; Ks before it 0.68 / 0.70 ×, 0.37 / 1.64 %); session 19's Kg, 2.5 % inside over
        // the validation frames, and the template itself (1.0 ×) fail them (notes/training.md).
        "skirt" => (0.8, 2.0),
        other => panic!("no bars for the {other} topology"),
    }
}

/// Validation motions of the shipped models (their card.json names them) × garments, with the
/// model folder of the garment's topology: each one its card lists must beat the template live; each
/// one it does not list must drape the baseline, saying why (a shipped model is validated for its
/// card's garments only).
const CASES: [(&str, &str, &str); 6] = [
    ("walk", "t-shirt", "body"),
    ("punch", "trousers", "body"),
    ("walk", "shorts", "body"),
    ("punch", "long-sleeve", "body"),
    ("walk", "skirt", "skirt"),
    ("punch", "dress", "skirt"),
];

#[test]
fn the_shipped_model_beats_the_skinned_template_on_validation_motions() {
    let dir = tempfile::tempdir().unwrap();
    if !repo().join("samples/models/trained").exists() {
        // Nothing ships yet (notes/training.md): the main command must say so and drape the baseline,
        // never pass off an untrained or worse network as the method.
        let out = dir.path().join("walk.pc2");
        let run = ok(drape()
            .args(["run", "--garment", "t-shirt", "--frames", "0..2", "--motion"])
            .arg(motion("walk"))
            .arg("--out")
            .arg(&out));
        let (stdout, stderr) = (
            String::from_utf8_lossy(&run.stdout),
            String::from_utf8_lossy(&run.stderr),
        );
        assert!(stderr.contains("falling back to the baseline"), "{stderr}");
        assert!(stdout.contains("draped with the baseline"), "{stdout}");
        return;
    }
    // A topology with no model shipped drapes the baseline and says so; one with a model must list
    // one of its cases on its card.
    let card = |topology: &str| -> Option<serde_json::Value> {
        let path = repo().join(format!("samples/models/trained/{topology}/card.json"));
        let text = std::fs::read_to_string(&path).ok()?;
        Some(serde_json::from_str(&text).unwrap())
    };
    let listed = |g: &str, c: &serde_json::Value| c["garments"].as_array().unwrap().iter().any(|v| v == g);
    assert!(card("body").is_some(), "the body model ships with its card");
    for topology in ["body", "skirt"] {
        if let Some(c) = card(topology) {
            assert!(
                CASES.iter().any(|(_, g, t)| *t == topology && listed(g, &c)),
                "the {topology} card lists none of {CASES:?}: {c}"
            );
        }
    }
    for (m, g, topology) in CASES {
        let Some(card) = card(topology).filter(|c| listed(g, c)) else {
            let out = dir.path().join(format!("{m}_{g}_gate.pc2"));
            let run = ok(drape()
                .args(["run", "--garment", g, "--frames", "0..2", "--motion"])
                .arg(motion(m))
                .arg("--out")
                .arg(&out));
            let stdout = String::from_utf8_lossy(&run.stdout);
            let why = if card(topology).is_some() {
                "validated for"
            } else {
                "no skirt model"
            };
            assert!(
                stdout.contains("draped with the baseline") && stdout.contains(why),
                "{g} has no shipped model that lists it, so it must drape the baseline and say why ({why}): {stdout}"
            );
            continue;
        };
        let stem = format!("humanoid3d_{m}");
        assert!(
            card["val_motions"]
                .as_array()
                .unwrap()
                .iter()
                .any(|v| v == stem.as_str()),
            "{stem} is not one of the shipped model's validation motions: {card}"
        );
        let sim = dir.path().join(format!("{m}_{g}_sim.pc2"));
        ok(drape()
            .args(["--quiet", "simulate", "--garment", g, "--motion"])
            .arg(motion(m))
            .arg("--out")
            .arg(&sim));
        let model = dir.path().join(format!("{m}_{g}_model.pc2"));
        let run = ok(drape()
            .args(["run", "--garment", g, "--no-push-out", "--with-body", "--motion"])
            .arg(motion(m))
            .arg("--out")
            .arg(&model));
        let stdout = String::from_utf8_lossy(&run.stdout);
        assert!(
            stdout.contains(&format!("draped with the model samples/models/trained/{topology}")),
            "{stdout}"
        );
        let base = dir.path().join(format!("{m}_{g}_base.pc2"));
        ok(drape()
            .args([
                "--quiet",
                "run",
                "--baseline",
                "--garment",
                g,
                "--no-push-out",
                "--motion",
            ])
            .arg(motion(m))
            .arg("--out")
            .arg(&base));
        let s = read_pc2(&sim);
        let (vm, vb) = (v2v_mm(&read_pc2(&model), &s), v2v_mm(&read_pc2(&base), &s));
        eprintln!(
            "{m} {g}: V2V model {vm:.2} mm, skinned template {vb:.2} mm ({:.2} ×)",
            vm / vb
        );
        assert!(vb > 5.0, "{m} {g}: the simulation is the template ({vb:.2} mm)");
        let (v2v_bar, inside_bar) = bars(topology);
        assert!(
            vm < v2v_bar * vb,
            "{m} {g}: the shipped model's V2V {vm:.2} mm is not below {v2v_bar} × the skinned template's {vb:.2} mm"
        );
        // Trained with the collision term, the model leaves few vertices inside the posed body before
        // the push-out (the body's faces and the `--with-body` cache: the body as it was draped on).
        let faces = default_body().unwrap().faces;
        let (drapes, bodies) = (read_pc2(&model), read_pc2(&model.with_extension("body.pc2")));
        let inside: f64 = drapes
            .iter()
            .zip(&bodies)
            .map(|(d, b)| {
                let v = |x: &Vec<[f32; 3]>| x.iter().map(|p| Vec3::from_array(*p)).collect::<Vec<_>>();
                inside_vertices(&v(d), &v(b), &faces).len() as f64 / d.len() as f64
            })
            .sum::<f64>()
            / drapes.len() as f64
            * 100.0;
        eprintln!("{m} {g}: {inside:.2} % of the model's vertices inside the body before the push-out");
        assert!(
            inside < inside_bar,
            "{m} {g}: {inside:.2} % of the vertices inside the body (bar {inside_bar} %)"
        );
    }
}

/// The shipped weights are found wherever drape runs from (they were looked for under the working
/// folder only, so `drape run` elsewhere silently draped the baseline), and `DRAPE_MODEL_DIR`
/// names another folder.
#[test]
fn the_shipped_model_is_found_from_any_working_folder() {
    let dir = tempfile::tempdir().unwrap();
    let run = |env: Option<&std::path::Path>| {
        let mut c = drape();
        c.current_dir(dir.path())
            .args(["run", "--garment", "trousers", "--frames", "0..3"])
            .arg("--motion")
            .arg(motion("walk"))
            .arg("--out")
            .arg(dir.path().join("w.pc2"));
        if let Some(e) = env {
            c.env("DRAPE_MODEL_DIR", e);
        }
        let out = ok(&mut c);
        (
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (stdout, _) = run(None);
    assert!(stdout.contains("draped with the model"), "{stdout}");
    let (stdout, stderr) = run(Some(&dir.path().join("nothing-here")));
    assert!(stdout.contains("draped with the baseline"), "{stdout}");
    assert!(stderr.contains("DRAPE_MODEL_DIR"), "{stderr}");
}
