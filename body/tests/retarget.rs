//! Retargeting onto the default body: rest-pose independence (T-pose vs A-pose vs arms-down sources of
//! one motion), AMASS vs BVH of one motion, the canonical space round trip, sanity of a real clip.

use std::path::{Path, PathBuf};

use drape_body::canonical::to_canonical;
use drape_body::default_body::default_body;
use drape_body::retarget::{Retargeter, retarget};
use drape_formats::motion::smpl::smpl24_skeleton;
use drape_formats::motion::{Motion, Skeleton, SkeletonKind, bvh, deepmimic};
use glam::{Quat, Vec3};

fn sample(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../samples/motions")
        .join(name)
}

/// Re-express a motion on a skeleton whose joint frames are turned by `c[j]` (world poses unchanged):
/// L′ = C_parent⁻¹ L C, offset′ = C_parent⁻¹ offset, end′ = C⁻¹ end. The new rest pose differs.
fn change_rest(m: &Motion, c: &[Quat]) -> Motion {
    let s = &m.skeleton;
    let cp = |j: usize| s.parents[j].map_or(Quat::IDENTITY, |p| c[p]);
    let skeleton = Skeleton {
        offsets: (0..s.len())
            .map(|j| {
                if j == 0 {
                    s.offsets[0]
                } else {
                    cp(j).inverse() * s.offsets[j]
                }
            })
            .collect(),
        end_offsets: (0..s.len())
            .map(|j| s.end_offsets[j].map(|e| c[j].inverse() * e))
            .collect(),
        ..s.clone()
    };
    let mut out = Motion { skeleton, ..m.clone() };
    for f in 0..m.frames() {
        for (j, cj) in c.iter().enumerate() {
            let k = f * s.len() + j;
            out.rotations[k] = (cp(j).inverse() * m.rotations[k] * *cj).normalize();
        }
    }
    out
}

/// Arms of the DeepMimic humanoid (arms down at rest, right on +Z) raised by `angle` from hanging.
fn arms_raised(m: &Motion, angle: f32) -> Motion {
    let mut c = vec![Quat::IDENTITY; m.joints()];
    for (side, sign) in [("right", 1.0f32), ("left", -1.0)] {
        // Rotating the frame by −angle about the forward axis (X) raises the rest arm towards ±Z.
        let q = Quat::from_rotation_x(sign * angle);
        for j in [format!("{side}_shoulder"), format!("{side}_elbow")] {
            c[m.skeleton.find(&j).unwrap()] = q;
        }
    }
    change_rest(m, &c)
}

fn max_joint_diff(a: &[Vec<Vec3>], b: &[Vec<Vec3>]) -> f32 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| p.distance(*q)))
        .fold(0.0, f32::max)
}

/// World positions of the joints that lie on the retargeted bones' axes: all but the finger joints,
/// whose off-axis offsets also see the twist about the bone, which a swing correction leaves free.
fn posed_joints(m: &Motion) -> Vec<Vec<Vec3>> {
    let body = default_body().unwrap();
    let poses = retarget(&body, &[], m, 0..m.frames()).unwrap();
    let hands = [body.joint("LeftHand").unwrap(), body.joint("RightHand").unwrap()];
    let keep: Vec<usize> = (0..body.num_joints())
        .filter(|&j| {
            !body.parents[j].is_some_and(|p| hands.contains(&p) || body.parents[p].is_some_and(|q| hands.contains(&q)))
        })
        .collect();
    poses
        .iter()
        .map(|p| {
            let j = body.pose(&[], p).joints;
            keep.iter().map(|&k| j[k]).collect()
        })
        .collect()
}

#[test]
fn t_pose_and_a_pose_sources_give_the_same_world_pose() {
    let walk = deepmimic::read(&sample("humanoid3d_walk.txt")).unwrap();
    let t = arms_raised(&walk, std::f32::consts::FRAC_PI_2);
    let a = arms_raised(&walk, 40f32.to_radians());
    // The source motions agree in world space (sanity of the construction)...
    for f in [0, 10, 20] {
        for (x, y) in walk.world(f).iter().zip(t.world(f)) {
            assert!(x.1.distance(y.1) < 1e-5);
        }
    }
    // ...and so do their retargeted body poses.
    let (jd, jt, ja) = (posed_joints(&walk), posed_joints(&t), posed_joints(&a));
    let (d_t, d_a) = (max_joint_diff(&jd, &jt), max_joint_diff(&jd, &ja));
    println!(
        "rest-pose independence: T-pose vs arms-down {:.4} mm, A-pose vs arms-down {:.4} mm",
        d_t * 1e3,
        d_a * 1e3
    );
    // 0.5 mm: f32 quaternion products over chains of up to 8 joints.
    assert!(d_t < 5e-4 && d_a < 5e-4, "{d_t} {d_a}");
    // The T-pose source at its rest pose puts the body's arms horizontal.
    let body = default_body().unwrap();
    let mut rest = t.clone();
    rest.rotations = vec![Quat::IDENTITY; t.joints()];
    rest.root_translation = vec![Vec3::new(0.0, 0.9, 0.0)];
    let p = body.pose(&[], &Retargeter::new(&body, &[], &rest).unwrap().pose(&rest, 0));
    let (la, lf) = (body.joint("LeftArm").unwrap(), body.joint("LeftForeArm").unwrap());
    let arm = (p.joints[lf] - p.joints[la]).normalize();
    assert!(arm.y.abs() < 0.02, "T-pose arm direction {arm:?}");
}

/// A synthetic SMPL motion: smooth angles on every joint, a walk forward, turning.
fn synthetic_smpl(frames: usize) -> (Vec<f64>, Vec<f64>) {
    let mut poses = vec![0.0; frames * 72];
    let mut trans = vec![0.0; frames * 3];
    for f in 0..frames {
        let t = f as f64 / 30.0;
        // Root: stand up (+90° about X, AMASS's Z-up) and a slow turn about world Z, as a rotation vector
        // of the composed rotation, computed in f64 via quaternions.
        let up = glam::DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2);
        let turn = glam::DQuat::from_rotation_z(0.3 * t);
        let (axis, angle) = (turn * up).to_axis_angle();
        let rv = axis * angle;
        poses[f * 72..f * 72 + 3].copy_from_slice(&[rv.x, rv.y, rv.z]);
        for k in 3..66 {
            poses[f * 72 + k] = 0.35 * ((k as f64) * 0.7 + t * 3.0).sin();
        }
        trans[f * 3..f * 3 + 3].copy_from_slice(&[0.4 * t, 0.1 * t, 0.92 + 0.02 * (t * 6.0).sin()]);
    }
    (poses, trans)
}

#[path = "../../formats/tests/motion_amass.rs"]
#[allow(dead_code)]
mod amass_writer;

#[test]
fn amass_and_bvh_of_one_motion_pose_the_body_alike() {
    let frames = 40;
    let (poses, trans) = synthetic_smpl(frames);
    let amass = drape_formats::motion::amass::parse(
        Path::new("m.npz"),
        &amass_writer::amass_npz(&poses, 72, &trans, 30.0, "neutral"),
    )
    .unwrap();
    // The BVH version, built independently of the AMASS reader: SMPL joints in Y-up, root rotation
    // converted by −90° about X, angles as ZXY Euler channels in degrees.
    let s = smpl24_skeleton();
    let c = Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    let mut rotations = vec![];
    let mut root = vec![];
    for f in 0..frames {
        for j in 0..24 {
            let a = &poses[f * 72 + j * 3..f * 72 + j * 3 + 3];
            let v = Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32);
            let q = if v.length() > 0.0 {
                Quat::from_axis_angle(v.normalize(), v.length())
            } else {
                Quat::IDENTITY
            };
            rotations.push(if j == 0 { c * q } else { q });
        }
        root.push(c * Vec3::new(trans[f * 3] as f32, trans[f * 3 + 1] as f32, trans[f * 3 + 2] as f32));
    }
    let m = Motion {
        source: "m.bvh".into(),
        fps: 30.0,
        skeleton: s,
        root_translation: root,
        rotations,
        translations: None,
        betas: None,
        gender: None,
    };
    let text = bvh::write(&m);
    let from_bvh = bvh::parse(
        Path::new("m.bvh"),
        text.as_bytes(),
        &bvh::BvhOptions { scale: Some(1.0) },
    )
    .unwrap();
    assert_eq!(from_bvh.skeleton.kind, SkeletonKind::Smpl24);
    let body = default_body().unwrap();
    let pa = retarget(&body, &[], &amass, 0..frames).unwrap();
    let pb = retarget(&body, &[], &from_bvh, 0..frames).unwrap();
    let mut worst = 0f32;
    for (x, y) in pa.iter().zip(&pb) {
        let (vx, vy) = (body.pose(&[], x), body.pose(&[], y));
        worst = vx
            .vertices
            .iter()
            .zip(&vy.vertices)
            .map(|(p, q)| p.distance(*q))
            .fold(worst, f32::max);
    }
    println!(
        "AMASS vs BVH after retargeting: max vertex difference {:.4} mm over {frames} frames",
        worst * 1e3
    );
    // Tolerance 0.5 mm: f32 Euler decomposition and text round trip.
    assert!(worst < 5e-4, "{worst}");
}

#[test]
fn canonical_space_round_trips() {
    let walk = deepmimic::read(&sample("humanoid3d_spin.txt")).unwrap();
    let body = default_body().unwrap();
    let r = Retargeter::new(&body, &[], &walk).unwrap();
    let rest_root = body.joints(&[])[0];
    for f in [0, 25, 50] {
        let pose = r.pose(&walk, f);
        let world = body.pose(&[], &pose);
        let (canon, g) = to_canonical(&pose, rest_root);
        let c = body.pose(&[], &canon);
        let worst = world
            .vertices
            .iter()
            .zip(&c.vertices)
            .map(|(w, v)| g.restore(*v).distance(*w))
            .fold(0.0, f32::max);
        assert!(worst < 1e-4, "frame {f}: {worst}");
        assert!(g.remove(world.vertices[100]).distance(c.vertices[100]) < 1e-4);
    }
}

#[test]
fn walk_keeps_feet_on_the_floor_and_moves_forward() {
    let walk = deepmimic::read(&sample("humanoid3d_walk.txt")).unwrap();
    let body = default_body().unwrap();
    let poses = retarget(&body, &[], &walk, 0..walk.frames()).unwrap();
    let lowest: Vec<f32> = poses
        .iter()
        .map(|p| {
            body.pose(&[], p)
                .vertices
                .iter()
                .map(|v| v.y)
                .fold(f32::INFINITY, f32::min)
        })
        .collect();
    let floor = lowest.iter().copied().fold(f32::INFINITY, f32::min);
    println!("walk: lowest vertex over the clip {floor:.3} m");
    assert!((-0.06..0.06).contains(&floor), "{floor}");
    let head = body.joint("Head").unwrap();
    let p0 = body.pose(&[], &poses[0]);
    assert!(p0.joints[head].y > 1.4);
    // DeepMimic walks along +X; the body must too.
    let last = body.pose(&[], poses.last().unwrap());
    assert!(last.joints[0].x - p0.joints[0].x > 0.5);
}

#[test]
fn unknown_skeletons_are_errors_naming_the_joints() {
    let mut m = deepmimic::read(&sample("humanoid3d_walk.txt")).unwrap();
    m.skeleton.names = (0..m.joints()).map(|j| format!("bone{j}")).collect();
    m.skeleton.kind = SkeletonKind::Other;
    let e = Retargeter::new(&default_body().unwrap(), &[], &m)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("humanoid3d_walk.txt") && e.contains("LeftUpLeg") && e.contains("bone0"),
        "{e}"
    );
}
