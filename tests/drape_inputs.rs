//! `drape run` on motions in BVH and AMASS form, not only DeepMimic: the caches validate (usd-core,
//! UsdValidation, numpy's PC2 reader) and hold the same drape as the same motion in another form.

mod common;

use std::process::Command;

use common::{drape, motion, ok, python, validator};
use drape_stages::formats::cache::read_pc2;
use drape_stages::formats::motion::{bvh, read_motion};

const FRAMES: usize = 10;

/// Drape `m` with the trousers (baseline) into `.usdc` + `.pc2`, validate, return the PC2 frames.
fn drape_and_check(m: &std::path::Path, dir: &std::path::Path) -> Vec<Vec<[f32; 3]>> {
    let (usd, pc2) = (dir.join("t.usdc"), dir.join("t.pc2"));
    ok(drape()
        .args(["run", "--garment", "trousers", "--baseline", "--quiet", "--no-push-out"])
        .args(["--frames", &format!("0..{FRAMES}")])
        .arg("--motion")
        .arg(m)
        .arg("--out")
        .arg(&usd)
        .arg("--out")
        .arg(&pc2));
    let report = validator("drape_outputs_check.py", &[&pc2, &FRAMES.to_string(), &"--usd", &usd]);
    assert!(report.contains("\"usd_validation_errors\": 0"), "{report}");
    read_pc2(&pc2).unwrap().frames
}

fn max_diff(a: &[Vec<[f32; 3]>], b: &[Vec<[f32; 3]>]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y))
        .map(|(p, q)| (0..3).map(|k| (p[k] - q[k]).abs()).fold(0.0, f32::max))
        .fold(0.0, f32::max)
}

#[test]
fn a_bvh_of_the_walk_drapes_like_the_deepmimic_walk() {
    let dir = tempfile::tempdir().unwrap();
    let walk = read_motion(&motion("walk")).unwrap();
    let bvh_path = dir.path().join("walk.bvh");
    std::fs::write(&bvh_path, bvh::write(&walk)).unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let from_bvh = drape_and_check(&bvh_path, &a);
    let from_deepmimic = drape_and_check(&motion("walk"), &b);
    let d = max_diff(&from_bvh, &from_deepmimic);
    assert!(d < 1e-3, "the BVH and the DeepMimic walk drape {d} m apart");
}

#[test]
fn an_amass_npz_drapes_and_moves_the_legs() {
    let dir = tempfile::tempdir().unwrap();
    let npz = dir.path().join("stride.npz");
    // A synthetic AMASS (SMPL-H, 156 values a frame) stride, in AMASS's own convention: Z up, so the
    // root is turned +90° about x (SMPL's Y-up body stands in the Z-up world) with the pelvis 0.9 m
    // up; hips swing ±0.5 rad about x in opposite phase at 60 fps; the root walks 1 m/s along y.
    let script = format!(
        "import numpy as np\n\
         f = {FRAMES}\n\
         t = np.arange(f) / 60.0\n\
         poses = np.zeros((f, 156))\n\
         poses[:, 0] = np.pi / 2\n\
         poses[:, 3] = 0.5 * np.sin(2 * np.pi * t * 3)\n\
         poses[:, 6] = -0.5 * np.sin(2 * np.pi * t * 3)\n\
         trans = np.stack([np.zeros(f), t, np.full(f, 0.9)], axis=1)\n\
         np.savez(r'{}', poses=poses, trans=trans, betas=np.zeros(16), mocap_framerate=np.array(60.0), gender=np.array('neutral'))\n",
        npz.display()
    );
    ok(Command::new(python()).args(["-c", &script]));
    let frames = drape_and_check(&npz, dir.path());
    // The body stands (Y up after the reader's conversion): the trousers reach from the waist, near
    // 1 m, to the ankles; a body lying on the floor (the clip read in the wrong up axis) spans 0.3 m.
    let (lo, hi) = frames[0]
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p[1]), hi.max(p[1]))
        });
    assert!(
        hi > 0.85 && lo < 0.2 && hi - lo > 0.7,
        "trousers span y {lo}..{hi}: the body is not standing"
    );
    // The legs swing: trouser vertices below the knees move between frames 0 and 4 by several cm.
    let low: Vec<usize> = (0..frames[0].len()).filter(|&i| frames[0][i][1] < 0.4).collect();
    assert!(low.len() > 50, "no trouser vertices below the knee");
    let moved = low
        .iter()
        .map(|&i| {
            let (p, q) = (frames[0][i], frames[4][i]);
            ((p[0] - q[0]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        })
        .fold(0.0, f32::max);
    // Root travel in 4 frames is 6.7 cm; the swing adds to it at the ankles.
    assert!(moved > 0.08, "lower legs moved only {moved} m");
}

/// drape's own outputs given back as motions: the skinned body of a `--with-body` GLB is the motion it
/// was draped on (the posed body from it equals the posed body from the original clip, to float
/// precision), and a morph-target cache, which has no skeleton, is refused saying so.
#[test]
fn drapes_own_glb_reads_back_as_its_motion_and_a_mesh_cache_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let glb = dir.path().join("run.glb");
    ok(drape()
        .args(["run", "--garment", "shorts", "--baseline", "--quiet", "--with-body"])
        .args(["--frames", &format!("0..{FRAMES}")])
        .arg("--motion")
        .arg(motion("walk"))
        .arg("--out")
        .arg(&glb));
    let pose = |m: &std::path::Path, out: &str| {
        let p = dir.path().join(out);
        ok(drape()
            .args(["body", "pose", "--quiet", "--motion"])
            .arg(m)
            .arg("--out")
            .arg(&p));
        common::read_pc2(&p)
    };
    let back = pose(&glb, "back.pc2");
    let original = pose(&motion("walk"), "original.pc2");
    assert_eq!(back.len(), FRAMES);
    let d = max_diff(&back, &original[..FRAMES]);
    assert!(
        d < 1e-5,
        "the body posed from drape's GLB is {d} m from the original motion's"
    );
    // A body-pose GLB is morph targets only: no skin to read.
    let cache = dir.path().join("cache.glb");
    ok(drape()
        .args(["body", "pose", "--quiet", "--motion"])
        .arg(motion("walk"))
        .args(["--frames", "0..3"])
        .arg("--out")
        .arg(&cache));
    let out = drape()
        .args(["body", "pose", "--motion"])
        .arg(&cache)
        .arg("--out")
        .arg(dir.path().join("x.pc2"))
        .output()
        .unwrap();
    common::refused(&out, &["cache.glb", "skins", "mesh cache", "no skin"]);
}
