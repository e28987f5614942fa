//! Bending rigidity against an analytic hinge: one free triangle hanging from a clamped one.
//!
//! The free vertex (mass m, at distance d from the hinge axis) turns the hinge by θ until the hinge's
//! moment balances gravity's: k θ = m g d cos θ, with k = B · 3|e|² / (A₁ + A₂) the hinge stiffness
//! for bending rigidity B.

use drape_sim::{ClothMesh, Fabric, SimConfig, Simulator};
use glam::Vec3;

/// Solve k θ = m g d cos θ for θ in [0, π/2] by bisection.
fn equilibrium(k: f32, mgd: f32) -> f32 {
    let (mut lo, mut hi) = (0.0f32, std::f32::consts::FRAC_PI_2);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if k * mid - mgd * mid.cos() > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn a_single_hinge_settles_at_the_analytic_angle() {
    let s = 0.02;
    // Square in the XZ plane split along the diagonal 0–2; vertex 1's triangle is free to swing down.
    let rest = vec![
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(s, 1.0, 0.0),
        Vec3::new(s, 1.0, s),
        Vec3::new(0.0, 1.0, s),
    ];
    let mesh = ClothMesh::new(rest, vec![[0, 1, 2], [0, 2, 3]]).unwrap();
    for fabric in Fabric::presets() {
        let mut sim = Simulator::new(&mesh, &fabric, SimConfig::default()).unwrap();
        for i in [0, 2, 3] {
            sim.pin(i);
        }
        for _ in 0..240 {
            sim.step(1.0 / 30.0, None).unwrap();
        }
        let m = sim.masses()[1];
        let d = s / 2f32.sqrt();
        let k = fabric.bending_rigidity * 3.0 * (2.0 * s * s) / (s * s);
        let want = equilibrium(k, m * 9.81 * d);
        let p = sim.positions()[1];
        // The free vertex rotates about the 0–2 axis: its drop is d · sin θ.
        let got = ((1.0 - p.y) / d).clamp(-1.0, 1.0).asin();
        eprintln!("{}: hinge angle {got:.4} rad, analytic {want:.4} rad", fabric.name);
        assert!(
            (got - want).abs() < 0.05 * want + 2e-3,
            "{}: {got} vs {want}",
            fabric.name
        );
    }
}
