//! A user's SMPL-format `.npz` loads through the same interface and poses as computed by hand.

use std::f32::consts::FRAC_PI_2;

use drape_body::skin::BodyPose;
use drape_formats::npz::NpzWriter;
use glam::{Quat, Vec3};

type Npz = NpzWriter<std::io::BufWriter<std::fs::File>>;

fn put(npz: &mut Npz, name: &str, shape: &[u64], v: &[f64]) {
    npz.array(name, shape, v).unwrap();
}

/// Two joints (root at the origin, child at (0, 1, 0)), four vertices, one beta that stretches y,
/// posedirs moving vertex 3 along x by the child's (R − I)[0][1] entry.
fn write_model(path: &std::path::Path) {
    let mut npz = NpzWriter::new(std::io::BufWriter::new(std::fs::File::create(path).unwrap()));
    let v = [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.2, 0.5, 0.0, 0.0, 2.0, 0.0];
    put(&mut npz, "v_template", &[4, 3], &v);
    // shapedirs [4, 3, 1]: y of every vertex scales by (1 + 0.1 β).
    let sd: Vec<f64> = (0..4).flat_map(|i| [0.0, v[i * 3 + 1] * 0.1, 0.0]).collect();
    put(&mut npz, "shapedirs", &[4, 3, 1], &sd);
    // posedirs [4, 3, 9]: only vertex 3, x, feature 1 ((R − I) row 0, column 1).
    let mut pd = vec![0.0; 4 * 3 * 9];
    pd[(3 * 3) * 9 + 1] = 0.5;
    put(&mut npz, "posedirs", &[4, 3, 9], &pd);
    // J_regressor [2, 4]: joint 0 = vertex 0, joint 1 = vertex 1.
    put(
        &mut npz,
        "J_regressor",
        &[2, 4],
        &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
    );
    // weights [4, 2]: vertex 2 on the root, 3 on the child, 1 half-half.
    put(&mut npz, "weights", &[4, 2], &[1.0, 0.0, 0.5, 0.5, 1.0, 0.0, 0.0, 1.0]);
    // kintree_table [2, 2], the root's parent written as u32::MAX, as the usual converters do.
    put(&mut npz, "kintree_table", &[2, 2], &[4294967295.0, 0.0, 0.0, 1.0]);
    put(&mut npz, "f", &[2, 3], &[0.0, 1.0, 2.0, 1.0, 3.0, 2.0]);
    npz.finish().unwrap();
}

#[test]
fn smpl_format_model_poses_as_computed_by_hand() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("smpl_small.npz");
    write_model(&path);
    let m = drape_body::default_body::load_body(Some(&path)).unwrap();
    assert_eq!((m.num_vertices(), m.num_joints(), m.num_betas), (4, 2, 1));
    assert_eq!(m.parents, vec![None, Some(0)]);
    // β = 1 stretches y by 1.1: the child joint at (0, 1.1, 0), vertex 3 at (0, 2.2, 0).
    // Pose: child turned 90° about Z. (R − I)[0][1] = −1, so posedirs add 0.5 · −1 = −0.5 to vertex 3's x
    // before skinning: (−0.5, 2.2, 0). Relative to the child (−0.5, 1.1, 0), rotated 90° about Z
    // (x, y) ↦ (−y, x): (−1.1, −0.5), plus the joint: (−1.1, 0.6, 0). Then trans (0, 0, 1).
    let pose = BodyPose {
        rotations: vec![Quat::IDENTITY, Quat::from_rotation_z(FRAC_PI_2)],
        trans: Vec3::Z,
    };
    let p = m.pose(&[1.0], &pose);
    let want3 = Vec3::new(-1.1, 0.6, 1.0);
    assert!((p.vertices[3] - want3).length() < 1e-5, "{:?}", p.vertices[3]);
    assert!((p.joints[1] - Vec3::new(0.0, 1.1, 1.0)).length() < 1e-5);
    // Vertex 2 (0.2, 0.55, 0) is rigid on the root: unchanged but for trans.
    assert!((p.vertices[2] - Vec3::new(0.2, 0.55, 1.0)).length() < 1e-5);
}

#[test]
fn broken_smpl_files_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.npz");
    std::fs::write(&path, b"PK\x03\x04 not really").unwrap();
    let e = drape_body::default_body::load_body(Some(&path))
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.npz"), "{e}");
    let good = dir.path().join("g.npz");
    write_model(&good);
    let bytes = std::fs::read(&good).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    assert!(drape_body::default_body::load_body(Some(&path)).is_err());
}
