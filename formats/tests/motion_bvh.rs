//! BVH write → read gives the same joint world positions (within 0.1 mm), on a real DeepMimic clip
//! and on a synthetic skeleton with animated non-root translations.

use std::path::{Path, PathBuf};

use drape_formats::motion::{Motion, bvh, deepmimic};
use glam::{Quat, Vec3};

fn sample(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../samples/motions")
        .join(name)
}

/// World positions by name (the writer may reorder joints depth-first).
fn max_world_diff(a: &Motion, b: &Motion) -> f32 {
    let mut worst = 0f32;
    for f in 0..a.frames() {
        let (wa, wb) = (a.world(f), b.world(f));
        for (j, name) in a.skeleton.names.iter().enumerate() {
            let k = b.skeleton.find(name).expect("joint survives the round trip");
            worst = worst.max(wa[j].1.distance(wb[k].1));
        }
    }
    worst
}

#[test]
fn deepmimic_walk_round_trips_through_bvh() {
    let m = deepmimic::read(&sample("humanoid3d_walk.txt")).unwrap();
    let text = bvh::write(&m);
    let back = bvh::parse(
        Path::new("walk.bvh"),
        text.as_bytes(),
        &bvh::BvhOptions { scale: Some(1.0) },
    )
    .unwrap();
    assert_eq!(back.frames(), m.frames());
    assert!((back.fps - m.fps).abs() < 1e-3);
    let d = max_world_diff(&m, &back);
    println!(
        "walk: max joint world position difference after BVH round trip {:.4} mm",
        d * 1e3
    );
    assert!(d < 1e-4, "{d} m");
}

#[test]
fn synthetic_translations_and_extreme_angles_round_trip() {
    // A chain with gimbal-prone angles (±90° pitch) and an animated middle translation.
    let mut m = deepmimic::read(&sample("humanoid3d_kick.txt")).unwrap();
    let jn = m.joints();
    let mut tr = Vec::with_capacity(m.frames() * jn);
    for f in 0..m.frames() {
        for j in 0..jn {
            let wobble = Vec3::new(0.01 * (f as f32 * 0.1).sin(), 0.0, 0.005 * j as f32);
            tr.push(if j == 0 {
                m.root_translation[f]
            } else {
                m.skeleton.offsets[j] + wobble
            });
        }
        let k = f * jn + 4;
        m.rotations[k] = Quat::from_rotation_x(std::f32::consts::FRAC_PI_2) * Quat::from_rotation_y(f as f32 * 0.05);
    }
    m.translations = Some(tr);
    let back = bvh::parse(
        Path::new("k.bvh"),
        bvh::write(&m).as_bytes(),
        &bvh::BvhOptions { scale: Some(1.0) },
    )
    .unwrap();
    let d = max_world_diff(&m, &back);
    println!("kick + translations: max difference {:.4} mm", d * 1e3);
    assert!(d < 1e-4, "{d} m");
}

#[test]
fn centimetre_files_are_scaled() {
    let m = deepmimic::read(&sample("humanoid3d_walk.txt")).unwrap();
    let mut cm = m.clone();
    for o in &mut cm.skeleton.offsets {
        *o *= 100.0;
    }
    for e in cm.skeleton.end_offsets.iter_mut().flatten() {
        *e *= 100.0;
    }
    for t in &mut cm.root_translation {
        *t *= 100.0;
    }
    let back = bvh::parse(
        Path::new("cm.bvh"),
        bvh::write(&cm).as_bytes(),
        &bvh::BvhOptions::default(),
    )
    .unwrap();
    assert!(max_world_diff(&m, &back) < 1e-4);
}
