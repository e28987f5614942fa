//! `drape body pose`: the posed body as an animation cache of any format (USD with velocities and
//! normals, checked by usd-core against the PC2 of the same frames; GLB by the Khronos validator) or
//! OBJs, and a format it cannot write refused before any work (it once wrote 164 OBJs for `--out
//! cart.usdc` and said it wrote the USD).

mod common;

use common::{drape, motion, ok, tree, validator};
use drape_stages::body::default_body::default_body;
use drape_stages::body::retarget;
use drape_stages::formats::cache::read_pc2;
use drape_stages::formats::motion::read_motion;

#[test]
fn body_pose_writes_every_cache_format_and_refuses_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for ext in ["usda", "pc2", "glb"] {
        let out = ok(drape()
            .args(["body", "pose", "--frames", "3..9"])
            .arg("--motion")
            .arg(motion("kick"))
            .arg("--out")
            .arg(d.join(format!("kick.{ext}"))));
        assert!(String::from_utf8_lossy(&out.stdout).contains("wrote 6 frame(s)"));
    }
    assert_eq!(
        tree(d),
        ["kick.glb", "kick.pc2", "kick.usda"].map(std::path::PathBuf::from)
    );
    // The PC2's frames are the body posed at frames 3..9.
    let model = default_body().unwrap();
    let m = read_motion(&motion("kick")).unwrap();
    let poses = retarget::retarget(&model, &[], &m, 3..9).unwrap();
    let pc2 = read_pc2(&d.join("kick.pc2")).unwrap();
    assert_eq!(pc2.frames.len(), 6);
    let want = model.pose(&[], &poses[4]).vertices;
    let e = pc2.frames[4]
        .iter()
        .zip(&want)
        .map(|(a, b)| (glam::Vec3::from(*a) - *b).length())
        .fold(0.0f32, f32::max);
    assert!(e < 1e-5, "frame 7 off by {e} m");
    // The USD holds the same points, velocities that are their central difference × fps, and passes
    // UsdValidation; the GLB validates.
    let report = validator(
        "drape_outputs_check.py",
        &[
            &d.join("kick.pc2"),
            &"6",
            &"--usd",
            &d.join("kick.usda"),
            &"--mesh",
            &"body",
            &"--expect-fps",
            &"30",
        ],
    );
    assert!(
        report.contains("usd_body_velocity_max_error") && report.contains("\"usd_validation_errors\": 0"),
        "{report}"
    );
    let v: serde_json::Value = serde_json::from_str(&validator("gltf_check.cjs", &[&d.join("kick.glb")])).unwrap();
    assert_eq!((&v["numErrors"], &v["numWarnings"]), (&0.into(), &0.into()), "{v}");
    // A format body pose cannot write: refused first, nothing written.
    let e = tempfile::tempdir().unwrap();
    for bad in ["kick.png", "kick.abc"] {
        let out = drape()
            .args(["body", "pose", "--frames", "0..3"])
            .arg("--motion")
            .arg(motion("kick"))
            .arg("--out")
            .arg(e.path().join(bad))
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1), "{bad}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(bad), "{bad}");
        assert!(tree(e.path()).is_empty(), "{bad} left files");
    }
}
