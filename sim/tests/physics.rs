//! Physical checks of the solver against situations with known outcomes.

use drape_sim::cloth::dihedral;
use drape_sim::collider::icosphere;
use drape_sim::metrics::{edge_strain, mechanical_energy, quality};
use drape_sim::{ClothMesh, Collider, Fabric, SimConfig, Simulator};
use glam::Vec3;

const DT: f32 = 1.0 / 30.0;

fn curtain(fabric: &Fabric) -> Simulator {
    // A 0.5 m square hanging in the XY plane from its top row.
    let grid = ClothMesh::grid(21, 21, 0.5, 0.0);
    let rest: Vec<Vec3> = grid.rest.iter().map(|p| Vec3::new(p.x, 1.0 - p.z, 0.0)).collect();
    let mesh = ClothMesh::new(rest, grid.triangles).unwrap();
    let mut sim = Simulator::new(&mesh, fabric, SimConfig::default()).unwrap();
    for i in 0..21 {
        sim.pin(i);
    }
    sim
}

#[test]
fn a_hanging_cloth_settles_to_rest() {
    for fabric in Fabric::presets() {
        let mut sim = curtain(&fabric);
        // A push so that there is motion to settle.
        let push: Vec<Vec3> = sim
            .positions()
            .iter()
            .map(|p| Vec3::new(0.0, 0.0, 0.5 * (1.0 - p.y)))
            .collect();
        let x = sim.positions().to_vec();
        sim.set_state(&x, Some(&push)).unwrap();
        let mut last = x;
        let mut moved = f32::MAX;
        for _ in 0..600 {
            sim.step(DT, None).unwrap();
            moved = sim
                .positions()
                .iter()
                .zip(&last)
                .map(|(a, b)| a.distance(*b))
                .fold(0.0, f32::max);
            last = sim.positions().to_vec();
        }
        let vmax = sim.velocities().iter().map(|v| v.length()).fold(0.0, f32::max);
        assert!(
            moved < 2e-4,
            "{}: still moving {moved} m per frame after 20 s",
            fabric.name
        );
        assert!(vmax < 1e-2, "{}: max speed {vmax} m/s after 20 s", fabric.name);
        let (mean, max) = edge_strain(sim.positions(), sim.stretch_links());
        assert!(mean < 0.03, "{}: mean strain {mean}, max {max}", fabric.name);
        // It hangs straight down under the pins, in the plane it started in.
        let bottom = sim.positions()[430];
        assert!(
            bottom.z.abs() < 0.01 && (bottom.y - 0.5).abs() < 0.02,
            "{}: bottom at {bottom:?}",
            fabric.name
        );
    }
}

#[test]
fn energy_does_not_grow_without_input() {
    // Released from horizontal, pinned along one edge: only gravity acts, damping and constraint
    // projection may only remove energy.
    let mesh = ClothMesh::grid(16, 16, 0.4, 1.0);
    let mut sim = Simulator::new(&mesh, &Fabric::silk(), SimConfig::default()).unwrap();
    for i in 0..16 {
        sim.pin(i);
    }
    let g = Vec3::new(0.0, -9.81, 0.0);
    let e0 = mechanical_energy(sim.positions(), sim.velocities(), &sim.masses(), g);
    let mut lowest = e0;
    for frame in 0..90 {
        sim.step(DT, None).unwrap();
        let e = mechanical_energy(sim.positions(), sim.velocities(), &sim.masses(), g);
        assert!(e <= e0 + 1e-6, "frame {frame}: energy {e} J above the initial {e0} J");
        lowest = lowest.min(e);
    }
    assert!(lowest < e0 - 1e-3, "the cloth never fell: energy {lowest} vs {e0}");
}

fn sphere_collider(center: Vec3, r: f32) -> (Collider, Vec<Vec3>) {
    let (pts, tris) = icosphere(center, r, 4);
    (Collider::new(tris, pts.len()), pts)
}

/// Drop a cloth on a sphere; returns the lowest cloth height at the end and checks every frame that no
/// vertex is inside the sphere.
fn drop_on_sphere(fabric: &Fabric) -> f32 {
    // A Cusick-style drape test: a 30 cm square centred on a 10 cm ball, 5 to 11 cm of overhang.
    let mesh = ClothMesh::grid(31, 31, 0.3, 0.11);
    let rest: Vec<Vec3> = mesh.rest.iter().map(|p| *p - Vec3::new(0.15, 0.0, 0.15)).collect();
    let mesh = ClothMesh::new(rest, mesh.triangles).unwrap();
    let mut sim = Simulator::new(&mesh, fabric, SimConfig::default()).unwrap();
    let (collider, pts) = sphere_collider(Vec3::ZERO, 0.1);
    let frame = collider.frame(pts).unwrap();
    for f in 0..75 {
        sim.step(DT, Some((&collider, &frame, &frame))).unwrap();
        // The mesh sphere lies within 0.6 mm inside the true one; allow that.
        let worst = sim.positions().iter().map(|p| p.length()).fold(f32::MAX, f32::min);
        assert!(
            worst >= 0.1 - 1e-3,
            "{}: frame {f}: a vertex is {worst} m from the centre",
            fabric.name
        );
        assert!(sim.positions().iter().all(|p| p.is_finite()));
    }
    let q = quality(sim.positions(), sim.stretch_links(), &collider, &frame, 0.05);
    assert_eq!(q.inside_percent, 0.0);
    // A hard contact case (the cloth's whole weight on a small ball): strain stays a few percent.
    assert!(q.mean_strain < 0.05, "{}: mean strain {}", fabric.name, q.mean_strain);
    // How much the cloth folds: the mean |dihedral angle| over its hinges. Limp fabric folds sharply.
    let folds = mesh
        .hinges()
        .iter()
        .map(|h| dihedral(h.v.map(|i| sim.positions()[i as usize])).0.abs())
        .sum::<f32>()
        / mesh.hinges().len() as f32;
    eprintln!(
        "{}: mean fold {folds:.4} rad, mean strain {:.4}",
        fabric.name, q.mean_strain
    );
    folds
}

#[test]
fn cloth_dropped_on_a_sphere_stays_outside_and_fabrics_differ() {
    let silk = drop_on_sphere(&Fabric::silk());
    let denim = drop_on_sphere(&Fabric::denim());
    drop_on_sphere(&Fabric::cotton());
    drop_on_sphere(&Fabric::leather());
    // Limp silk folds more sharply than stiff denim.
    assert!(silk > 1.2 * denim, "silk folds {silk} rad, denim {denim} rad");
}

#[test]
fn a_fast_sphere_does_not_tunnel_through_the_cloth() {
    // A 15 cm ball punches up through a cloth pinned at its corners at 6 m/s (20 cm per frame, more
    // than the ball's radius): substeps must adapt so no vertex ends up inside.
    let mesh = ClothMesh::grid(25, 25, 0.8, 0.0);
    let rest: Vec<Vec3> = mesh.rest.iter().map(|p| *p - Vec3::new(0.4, 0.0, 0.4)).collect();
    let mesh = ClothMesh::new(rest, mesh.triangles).unwrap();
    let mut sim = Simulator::new(&mesh, &Fabric::cotton(), SimConfig::default()).unwrap();
    for i in [0, 24, 600, 624] {
        sim.pin(i);
    }
    let (collider, pts) = sphere_collider(Vec3::ZERO, 0.15);
    let at = |y: f32| {
        collider
            .frame(pts.iter().map(|p| *p + Vec3::new(0.0, y, 0.0)).collect())
            .unwrap()
    };
    let speed = 6.0;
    let (mut max_substeps, mut top) = (0, f32::MIN);
    for f in 0..10 {
        let (y0, y1) = (-0.4 + speed * DT * f as f32, -0.4 + speed * DT * (f + 1) as f32);
        let stats = sim.step(DT, Some((&collider, &at(y0), &at(y1)))).unwrap();
        max_substeps = max_substeps.max(stats.substeps);
        top = top.max(sim.positions().iter().map(|p| p.y).fold(f32::MIN, f32::max));
        let centre = Vec3::new(0.0, y1, 0.0);
        let worst = sim
            .positions()
            .iter()
            .map(|p| p.distance(centre))
            .fold(f32::MAX, f32::min);
        assert!(
            worst >= 0.15 - 1e-3,
            "frame {f}: a vertex is {worst} m from the ball's centre (tunnelled)"
        );
    }
    assert!(
        max_substeps > SimConfig::default().min_substeps,
        "substeps never adapted to the fast ball"
    );
    // The ball carried the cloth up with it (until the cloth, held at its corners, slid off).
    assert!(
        top > 0.3,
        "the cloth stayed behind (highest {top} m): the ball went through it"
    );
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let mesh = ClothMesh::grid(4, 4, 0.1, 0.0);
    let mut sim = Simulator::new(&mesh, &Fabric::cotton(), SimConfig::default()).unwrap();
    assert!(sim.step(0.0, None).is_err());
    assert!(sim.step(f32::NAN, None).is_err());
    assert!(sim.set_state(&[Vec3::ZERO; 3], None).is_err());
    let (collider, pts) = sphere_collider(Vec3::ZERO, 0.3);
    let err = collider.frame(pts[..10].to_vec()).unwrap_err();
    assert!(err.to_string().contains("10 points"), "{err}");
    let full = collider.frame(pts.clone()).unwrap();
    let short = drape_sim::ColliderFrame {
        points: pts[..10].to_vec(),
        normals: full.normals[..10].to_vec(),
    };
    let err = sim.step(DT, Some((&collider, &short, &full))).unwrap_err();
    assert!(err.to_string().contains("10 points"), "{err}");
}
