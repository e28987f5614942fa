//! Canonical space: unpose then skin returns the posed garment (within 0.1 mm), and skinning a
//! zero-offset garment agrees with the body model's own posing (an independent reference).

mod garment_common;

use drape_body::BodyPose;
use drape_body::garment::template::{self, GarmentKind, GarmentParams};
use drape_body::garment::{Topology, skirt::skirt_topology};
use drape_body::unpose::GarmentFrame;
use glam::{Quat, Vec3};

fn pose(m: &drape_body::BodyModel) -> BodyPose {
    let mut p = BodyPose::rest(m.num_joints());
    for (j, (name, axis, angle)) in [
        ("LeftArm", Vec3::Z, 0.8),
        ("RightForeArm", Vec3::Y, -1.2),
        ("LeftUpLeg", Vec3::X, -0.9),
        ("RightLeg", Vec3::X, 1.1),
        ("Spine1", Vec3::new(0.3, 1.0, 0.2), 0.4),
        ("LowerBack", Vec3::X, 0.3),
    ]
    .iter()
    .enumerate()
    {
        let _ = j;
        if let Some(i) = m.joint(name) {
            p.rotations[i] = Quat::from_axis_angle(axis.normalize(), *angle);
        }
    }
    p.rotations[0] = Quat::from_axis_angle(Vec3::new(0.2, 1.0, -0.1).normalize(), 2.2);
    p.trans = Vec3::new(1.5, 0.2, -3.0);
    p
}

#[test]
fn unpose_then_skin_is_the_identity_within_a_tenth_of_a_millimetre() {
    let m = garment_common::body();
    let betas = [1.0, -0.5, 0.3];
    let (b, s) = (Topology::body(&m), skirt_topology(&m).unwrap());
    for (kind, topo) in [
        (GarmentKind::LongSleeve, &b),
        (GarmentKind::Trousers, &b),
        (GarmentKind::Dress, &s),
    ] {
        let g = template::make(&m, topo, kind, &GarmentParams::default_for(kind), &betas).unwrap();
        let f = GarmentFrame::new(&m, &topo.binding.subset(&g.vertices), &betas, &pose(&m));
        // A "draped" garment: the skinned template plus a wobble, as a simulator would leave it.
        let posed: Vec<Vec3> = f
            .skin(&g.rest)
            .iter()
            .enumerate()
            .map(|(i, p)| *p + Vec3::new((i as f32 * 0.37).sin(), (i as f32 * 0.11).cos(), 0.3) * 0.01)
            .collect();
        let canon = f.unpose(&posed);
        let back = f.skin(&canon);
        let worst = posed.iter().zip(&back).map(|(a, b)| a.distance(*b)).fold(0.0, f32::max);
        println!("{}: unpose → skin worst {:.4} mm", kind.name(), worst * 1e3);
        assert!(worst < 1e-4, "{}: {} mm", kind.name(), worst * 1e3);
        // And the other way: skin → unpose returns the canonical garment.
        let again = f.unpose(&f.skin(&g.rest));
        let worst = again
            .iter()
            .zip(&g.rest)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f32::max);
        assert!(worst < 1e-4, "{}: {} mm", kind.name(), worst * 1e3);
    }
}

/// The canonical tangent planes: for canonical points off the template, `(x − b)·m` equals the
/// signed distance of the skinned point from the posed plane (computed here in world space), on a
/// bent, shaped, translated body where the blended transforms are far from rigid.
#[test]
fn unposed_planes_measure_the_posed_distance_of_skinned_points() {
    let m = garment_common::body();
    let betas = [1.0, -0.5, 0.3];
    let topo = Topology::body(&m);
    let g = template::make(
        &m,
        &topo,
        GarmentKind::Trousers,
        &GarmentParams::default_for(GarmentKind::Trousers),
        &betas,
    )
    .unwrap();
    let f = GarmentFrame::new(&m, &topo.binding.subset(&g.vertices), &betas, &pose(&m));
    let posed = f.skin(&g.rest);
    // A plane per vertex near its posed point, with an arbitrary unit normal.
    let q: Vec<Vec3> = posed
        .iter()
        .enumerate()
        .map(|(i, p)| *p + Vec3::new(0.01, -0.02 * (i as f32).sin(), 0.005))
        .collect();
    let n: Vec<Vec3> = (0..posed.len())
        .map(|i| Vec3::new((i as f32 * 0.7).cos(), 0.5, (i as f32 * 0.3).sin()).normalize())
        .collect();
    let (b, mm) = f.unpose_planes(&q, &n);
    let x: Vec<Vec3> = g
        .rest
        .iter()
        .enumerate()
        .map(|(i, r)| *r + Vec3::new(0.0, 0.003, 0.02 * (i as f32 * 0.9).cos()))
        .collect();
    let skinned = f.skin(&x);
    let mut worst = 0.0f32;
    let mut stretched = 0usize;
    for i in 0..x.len() {
        let want = (skinned[i] - q[i]).dot(n[i]);
        let got = (x[i] - b[i]).dot(mm[i]);
        worst = worst.max((want - got).abs());
        stretched += ((mm[i].length() - 1.0).abs() > 0.01) as usize;
    }
    println!(
        "worst {:.5} mm over {} vertices, {stretched} with a stretched plane normal",
        worst * 1e3,
        x.len()
    );
    assert!(worst < 1e-5, "{} mm", worst * 1e3);
    // The shaped body's blended transforms are not rotations, so the normal's length matters.
    assert!(stretched > 0);
}

#[test]
fn skinning_a_zero_offset_garment_matches_the_body_model() {
    let m = garment_common::body();
    let betas = [0.8, 0.4];
    let b = Topology::body(&m);
    let mut p = GarmentParams::for_fit(GarmentKind::TShirt, drape_body::garment::Fit::Skin);
    p.looseness = 0.0;
    let g = template::make(&m, &b, GarmentKind::TShirt, &p, &betas).unwrap();
    let pz = pose(&m);
    let f = GarmentFrame::new(&m, &b.binding.subset(&g.vertices), &betas, &pz);
    let ours = f.skin(&g.rest);
    let body = m.pose(&betas, &pz);
    let worst = g
        .vertices
        .iter()
        .zip(&ours)
        .map(|(&v, q)| body.vertices[v as usize].distance(*q))
        .fold(0.0, f32::max);
    assert!(worst < 2e-5, "{} mm", worst * 1e3);
    // The global orientation is really removed: canonical posed positions do not depend on it.
    let mut turned = pz.clone();
    turned.rotations[0] = Quat::IDENTITY;
    turned.trans = Vec3::ZERO;
    let f2 = GarmentFrame::new(&m, &b.binding.subset(&g.vertices), &betas, &turned);
    let a = f.skin_canonical(&g.rest);
    let c = f2.skin_canonical(&g.rest);
    assert!(a.iter().zip(&c).all(|(x, y)| x.distance(*y) < 1e-5));
}
