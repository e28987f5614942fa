//! AMASS `.npz` against a hand-computed pose; CLOTH3D `info.mat` of the same data gives the same
//! motion; bad files are errors naming file and field.

use std::f64::consts::FRAC_PI_2;
use std::io::Cursor;
use std::path::Path;

use drape_formats::motion::{Gender, amass, cloth3d, mat5};
use drape_formats::npz::NpzWriter;
use glam::Vec3;

/// Write an AMASS-style npz: `poses` [F, stride], `trans` [F, 3], `betas` [16], `gender`, rate.
pub fn amass_npz(poses: &[f64], stride: usize, trans: &[f64], fps: f64, gender: &str) -> Vec<u8> {
    let frames = poses.len() / stride;
    let mut npz = NpzWriter::new(Cursor::new(Vec::new()));
    npz.array("poses", &[frames as u64, stride as u64], poses).unwrap();
    let trans_shape = if trans.len().is_multiple_of(3) {
        vec![trans.len() as u64 / 3, 3]
    } else {
        vec![trans.len() as u64]
    };
    npz.array("trans", &trans_shape, trans).unwrap();
    let betas: Vec<f64> = (0..16).map(|i| i as f64 * 0.1).collect();
    npz.array("betas", &[16], &betas).unwrap();
    npz.array("mocap_framerate", &[], &[fps]).unwrap();
    npz.strings("gender", &[], &[gender]).unwrap();
    npz.finish().unwrap().into_inner()
}

/// One frame: root turned +90° about AMASS's X (the usual Z-up fix, so the body stands up), left hip
/// flexed 90° about X, trans (1, 2, 0.9).
fn pose_frame() -> (Vec<f64>, Vec<f64>) {
    let mut p = vec![0.0; 72];
    p[0] = FRAC_PI_2; // root_orient about X
    p[3] = -FRAC_PI_2; // left_hip (joint 1) about X
    (p, vec![1.0, 2.0, 0.9])
}

#[test]
fn smpl_npz_matches_hand_computed_pose() {
    let (p, t) = pose_frame();
    let bytes = amass_npz(&p, 72, &t, 120.0, "female");
    let m = amass::parse(Path::new("a.npz"), &bytes).unwrap();
    assert_eq!(m.frames(), 1);
    assert_eq!(m.fps, 120.0);
    assert_eq!(m.gender, Some(Gender::Female));
    assert_eq!(m.betas.as_ref().unwrap().len(), 16);
    // By hand: Z-up → Y-up is −90° about X, cancelling the +90° root_orient, so the body stands in its
    // rest frame (facing +Z). trans (1, 2, 0.9) in Z-up is (1, 0.9, −2) in Y-up.
    let w = m.world(0);
    let root = Vec3::new(1.0, 0.9, -2.0);
    assert!((w[0].1 - root).length() < 1e-5, "{:?}", w[0].1);
    // Left hip offset (0.06, −0.09, 0); knee offset (0.04, −0.38, 0) rotated −90° about X:
    // (x, y, z) ↦ (x, z, −y) for −90° → (0.04, 0, 0.38): the thigh points forward (+Z).
    let hip = root + Vec3::new(0.06, -0.09, 0.0);
    let knee = hip + Vec3::new(0.04, 0.0, 0.38);
    assert!((w[1].1 - hip).length() < 1e-5);
    assert!((w[4].1 - knee).length() < 1e-5, "{:?} vs {knee:?}", w[4].1);
}

#[test]
fn smplh_and_smplx_widths_read() {
    for stride in [156, 165] {
        let mut p = vec![0.0; stride * 2];
        p[stride + 5] = 0.3;
        let m = amass::parse(Path::new("h.npz"), &amass_npz(&p, stride, &[0.0; 6], 60.0, "male")).unwrap();
        assert_eq!((m.frames(), m.joints()), (2, 24));
    }
}

#[test]
fn bad_amass_files_name_the_field() {
    let (p, t) = pose_frame();
    let e = amass::parse(Path::new("z.npz"), &amass_npz(&p, 72, &t, 0.0, "male"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("z.npz") && e.contains("mocap_framerate"), "{e}");
    let e = amass::parse(Path::new("w.npz"), &amass_npz(&p[..70], 70, &t, 30.0, "male"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("poses") && e.contains("72, 156 or 165"), "{e}");
    let mut nan = p.clone();
    nan[13] = f64::NAN;
    let e = amass::parse(Path::new("n.npz"), &amass_npz(&nan, 72, &t, 30.0, "male"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("frame 0") && e.contains("left_knee") && e.contains("not finite"),
        "{e}"
    );
    let e = amass::parse(Path::new("t.npz"), &amass_npz(&p, 72, &t[..2], 30.0, "male"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("trans"), "{e}");
    let e = amass::parse(Path::new("g.npz"), &amass_npz(&p, 72, &t, 30.0, "robot"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("gender"), "{e}");
    let good = amass_npz(&p, 72, &t, 30.0, "male");
    for cut in [0, 10, good.len() / 2, good.len() - 1] {
        assert!(
            amass::parse(Path::new("c.npz"), &good[..cut]).is_err(),
            "truncated at {cut} parsed"
        );
    }
}

#[test]
fn cloth3d_info_mat_equals_amass_of_same_data() {
    let frames = 3;
    let mut poses = vec![0.0; 72 * frames];
    let mut trans = vec![0.0; 3 * frames];
    for f in 0..frames {
        for k in 0..72 {
            poses[f * 72 + k] = ((f * 72 + k) as f64 * 0.37).sin() * 0.4;
        }
        trans[f * 3..f * 3 + 3].copy_from_slice(&[f as f64 * 0.1, 0.2, 1.0]);
    }
    let a = amass::parse(Path::new("a.npz"), &amass_npz(&poses, 72, &trans, 30.0, "male")).unwrap();
    // MATLAB is column-major: [72, F] holds frame after frame, the same flat order as [F, 72] row-major.
    let mat = mat5::write::mat_file(
        "info",
        &[
            ("poses", mat5::write::double("poses", &[72, frames], &poses)),
            ("trans", mat5::write::double("trans", &[3, frames], &trans)),
            ("shape", mat5::write::double("shape", &[10, 1], &[0.5; 10])),
            ("gender", mat5::write::double("gender", &[1, 1], &[1.0])),
        ],
        true,
    );
    let c = cloth3d::parse(Path::new("info.mat"), &mat).unwrap();
    assert_eq!(c.gender, Some(Gender::Male));
    assert_eq!(c.betas.as_deref(), Some(&[0.5f32; 10][..]));
    for f in 0..frames {
        for (x, y) in a.world(f).iter().zip(c.world(f)) {
            assert!(x.1.distance(y.1) < 1e-6);
        }
    }
    let e = cloth3d::parse(Path::new("info.mat"), &mat[..mat.len() - 5])
        .unwrap_err()
        .to_string();
    assert!(e.contains("info.mat"), "{e}");
}
