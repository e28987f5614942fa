//! `drape run --report`: the quality report's figures equal an independent computation on the PC2 caches
//! the same run wrote (edge strain against the garment's rest mesh, second differences of the points,
//! the simulator's own signed-distance inside test), its verdict follows the thresholds and fails a run
//! with status 3 while keeping the caches, and a bad report path fails before any work.

mod common;

use std::path::Path;

use common::{drape, motion, tree};
use drape_stages::body::default_body::default_body;
use drape_stages::formats::cache::read_pc2;
use drape_stages::garment::{BodyAssets, GarmentSpec};
use drape_stages::sim::Collider;
use drape_stages::sim::metrics::quality;
use glam::Vec3;

const FRAMES: usize = 10;

fn run(d: &Path, name: &str, extra: &[&str]) -> std::process::Output {
    drape()
        .args(["run", "--baseline", "--garment", "shorts", "--with-body"])
        .arg("--motion")
        .arg(motion("punch"))
        .args(["--frames", &format!("20..{}", 20 + FRAMES)])
        .arg("--out")
        .arg(d.join(format!("{name}.pc2")))
        .arg("--report")
        .arg(d.join(format!("{name}.json")))
        .args(extra)
        .output()
        .unwrap()
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// Share (%) of `points` inside the body, by the simulator's signed distance (a second implementation
/// beside the post stage's closest point and interpolated normal).
fn inside_by_sim(points: &[Vec3], body: &[Vec3], faces: &[[u32; 3]]) -> f64 {
    let c = Collider::new(faces.to_vec(), body.len());
    let f = c.frame(body.to_vec()).unwrap();
    quality(points, &[], &c, &f, 0.05).inside_percent as f64
}

fn v3(p: &[[f32; 3]]) -> Vec<Vec3> {
    p.iter().map(|&a| Vec3::from(a)).collect()
}

#[test]
fn report_figures_match_an_independent_computation_on_the_caches() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (name, extra) in [
        ("pushed", &[][..]),
        ("raw", &["--no-push-out", "--max-inside-pct", "off"][..]),
    ] {
        let out = run(d, name, extra);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(String::from_utf8_lossy(&out.stdout).contains("pass"));
    }
    let model = default_body().unwrap();
    let g = BodyAssets::new(model.clone())
        .garment(&GarmentSpec::parse("shorts").unwrap())
        .unwrap()
        .garment;
    // The rest mesh's edges, each once, from the faces (own loop, not the crate's helper).
    let mut edges = std::collections::BTreeSet::new();
    for f in &g.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            edges.insert((a.min(b), a.max(b)));
        }
    }
    let pushed = read_pc2(&d.join("pushed.pc2")).unwrap();
    let raw = read_pc2(&d.join("raw.pc2")).unwrap();
    let body = read_pc2(&d.join("pushed.body.pc2")).unwrap();
    let r = json(&d.join("pushed.json"));
    assert_eq!(r["format"], "drape-quality-report");
    assert_eq!(r["pass"], true);
    let shot = &r["shots"][0];
    let frames = shot["per_frame"].as_array().unwrap();
    assert_eq!(frames.len(), FRAMES);
    let fps = 30.0f64; // the punch clip's rate
    let acc = |f: &[Vec<[f32; 3]>], t: usize| -> f64 {
        let n = f[t].len() as f64;
        (0..f[t].len())
            .map(|i| {
                let p = |k: usize| Vec3::from(f[k][i]).as_dvec3();
                (p(t + 1) - 2.0 * p(t) + p(t - 1)).length()
            })
            .sum::<f64>()
            / n
            * fps
            * fps
    };
    let mut worst = [0f64; 5];
    for (t, fr) in frames.iter().enumerate() {
        assert_eq!(fr["frame"].as_u64(), Some(20 + t as u64));
        let p = v3(&pushed.frames[t]);
        let (mut sum, mut max) = (0.0f64, 0.0f64);
        for &(a, b) in &edges {
            let l0 = g.rest[a as usize].distance(g.rest[b as usize]) as f64;
            let s = ((p[a as usize].distance(p[b as usize]) as f64 - l0).abs() / l0) * 100.0;
            sum += s;
            max = max.max(s);
        }
        let f = |k: &str| fr[k].as_f64();
        worst[0] = worst[0].max((f("mean_strain_percent").unwrap() - sum / edges.len() as f64).abs());
        worst[1] = worst[1].max((f("max_strain_percent").unwrap() - max).abs() / max);
        let b = v3(&body.frames[t]);
        // Inside before the push-out is what the run without it left; after, what this one wrote.
        let before = inside_by_sim(&v3(&raw.frames[t]), &b, &model.faces);
        let after = inside_by_sim(&p, &b, &model.faces);
        worst[2] = worst[2].max((f("inside_percent").unwrap() - before).abs());
        worst[3] = worst[3].max((f("inside_after_percent").unwrap() - after).abs());
        if t == 0 || t + 1 == FRAMES {
            assert!(fr["garment_acceleration"].is_null() && fr["body_acceleration"].is_null());
        } else {
            let (ga, ba) = (acc(&pushed.frames, t), acc(&body.frames, t));
            worst[4] = worst[4].max((f("garment_acceleration").unwrap() - ga).abs() / ga);
            worst[4] = worst[4].max((f("body_acceleration").unwrap() - ba).abs() / ba);
        }
    }
    // Strain to float precision (mean in percentage points, max relative); the two inside tests
    // differ only on vertices within float error of the surface: 0.1 percentage point is ~1 vertex of
    // the shorts' 1,300; accelerations relative (second differences of f32 points in f64).
    assert!(worst[0] < 1e-3 && worst[1] < 1e-4, "strain off by {worst:?}");
    assert!(worst[2] < 0.1 && worst[3] < 0.1, "inside share off by {worst:?}");
    assert!(worst[4] < 1e-3, "acceleration off by {worst:?}");
    // Some vertices were inside on this punch and the push-out removed most of them: the test sees both.
    let s = &shot["summary"];
    assert!(s["inside_percent"]["max"].as_f64().unwrap() > 0.5, "{s}");
    assert!(s["inside_after_percent"]["max"].as_f64().unwrap() < s["inside_percent"]["max"].as_f64().unwrap());
    // Without the push-out the "after" share is the "before" one.
    let raw_r = json(&d.join("raw.json"));
    let rf = &raw_r["shots"][0]["per_frame"][3];
    assert_eq!(rf["inside_percent"], rf["inside_after_percent"]);
}

#[test]
fn a_failed_verdict_exits_3_and_keeps_the_caches_and_bad_report_paths_fail_first() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = run(d, "strict", &["--max-mean-strain-pct", "0.5", "--max-jitter", "off"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("max_mean_strain_pct") || stderr.contains("max_mean_strain_percent"),
        "{stderr}"
    );
    let r = json(&d.join("strict.json"));
    assert_eq!(r["pass"], false);
    let checks = r["shots"][0]["checks"].as_array().unwrap();
    let names: Vec<&str> = checks.iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        ["max_inside_percent", "max_mean_strain_percent"],
        "jitter off, edge strain off by default"
    );
    assert_eq!(checks[1]["pass"], false);
    assert_eq!(checks[0]["pass"], true);
    assert_eq!(
        tree(d),
        ["strict.body.pc2", "strict.json", "strict.pc2"].map(std::path::PathBuf::from)
    );

    // Bad report paths and thresholds: refused before any work, nothing written.
    let e = tempfile::tempdir().unwrap();
    for (args, named) in [
        (vec!["--report", "r.txt"], "r.txt"),
        (vec!["--report", "/nonexistent/dir/r.json"], "/nonexistent/dir"),
        (vec!["--max-jitter", "-1", "--report", "r.json"], "-1"),
    ] {
        let out = drape()
            .current_dir(e.path())
            .args(["run", "--baseline", "--garment", "shorts", "--out", "a.pc2"])
            .arg("--motion")
            .arg(motion("punch"))
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_ne!(out.status.code(), Some(0), "{args:?}");
        assert!(stderr.contains(named), "{args:?}: {stderr}");
        assert!(tree(e.path()).is_empty(), "{args:?} left files");
    }
}
