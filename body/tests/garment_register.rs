//! Registration of a garment OBJ onto the body topology: accuracy against a known answer, clear errors.

mod garment_common;

use drape_body::garment::register::{RegisterError, RegisterOptions, register};
use drape_body::garment::template::{self, GarmentKind, GarmentParams};
use drape_body::garment::{Topology, mesh};
use glam::Vec3;

#[test]
fn a_template_registers_onto_itself() {
    let m = garment_common::body();
    let b = Topology::body(&m);
    let g = template::make(
        &m,
        &b,
        GarmentKind::TShirt,
        &GarmentParams::default_for(GarmentKind::TShirt),
        &[],
    )
    .unwrap();
    let r = register("tee", &g.rest, &g.faces, &b, &RegisterOptions::default()).unwrap();
    // The user mesh is the t-shirt itself: every user vertex lies on the registered surface.
    assert!(
        r.error_mean < 1e-3 && r.covered > 0.97,
        "mean {} mm, covered {}",
        r.error_mean * 1e3,
        r.covered
    );
    // Its registered vertices are the template's (plus maybe a ring at the openings).
    let mask = r.garment.mask(b.rest.len());
    let kept = g.vertices.iter().filter(|&&v| mask[v as usize]).count();
    assert!(
        kept as f32 > 0.97 * g.num_vertices() as f32,
        "{kept} of {}",
        g.num_vertices()
    );
    // Registered positions are on the user surface, and the anchors rebuild them.
    let rebuilt = r.rebuild(&g.rest, &g.faces);
    for (a, b) in rebuilt.iter().zip(&r.garment.rest) {
        assert!(a.distance(*b) < 1e-6);
    }
    // A moved copy rebuilds moved.
    let moved: Vec<Vec3> = g.rest.iter().map(|p| *p + Vec3::X).collect();
    assert!(
        r.rebuild(&moved, &g.faces)
            .iter()
            .zip(&rebuilt)
            .all(|(a, b)| (*a - *b - Vec3::X).length() < 1e-5)
    );
}

#[test]
fn broken_or_misplaced_garments_give_clear_errors() {
    let m = garment_common::body();
    let b = Topology::body(&m);
    let g = template::make(
        &m,
        &b,
        GarmentKind::Shorts,
        &GarmentParams::default_for(GarmentKind::Shorts),
        &[],
    )
    .unwrap();
    // Disconnected: a stray triangle far away.
    let (mut v, mut f) = (g.rest.clone(), g.faces.clone());
    let n = v.len() as u32;
    v.extend([Vec3::splat(3.0), Vec3::new(3.1, 3.0, 3.0), Vec3::new(3.0, 3.1, 3.0)]);
    f.push([n, n + 1, n + 2]);
    let e = register("shorts", &v, &f, &b, &RegisterOptions::default()).unwrap_err();
    assert!(
        matches!(e, RegisterError::Mesh { .. }) && e.to_string().contains("disconnected"),
        "{e}"
    );
    // Non-manifold: a fin on an edge.
    let (mut v, mut f) = (g.rest.clone(), g.faces.clone());
    v.push(g.rest[g.faces[0][0] as usize] + Vec3::Y * 0.01);
    f.push([g.faces[0][0], g.faces[0][1], n]);
    let e = register("shorts", &v, &f, &b, &RegisterOptions::default()).unwrap_err();
    assert!(e.to_string().contains("non-manifold"), "{e}");
    // Off the body: 1 m to the side.
    let away: Vec<Vec3> = g.rest.iter().map(|p| *p + Vec3::X).collect();
    let e = register("shorts", &away, &g.faces, &b, &RegisterOptions::default()).unwrap_err();
    assert!(matches!(e, RegisterError::OffBody { .. }), "{e}");
    // Too far out to be represented (a 4× inflated garment touches the body only in places).
    let fat: Vec<Vec3> = g.rest.iter().map(|p| Vec3::new(p.x * 1.6, p.y, p.z * 1.6)).collect();
    let opts = RegisterOptions::default();
    let e = register("shorts", &fat, &g.faces, &b, &opts).unwrap_err();
    assert!(e.to_string().contains("does not fit"), "{e}");
    // The figures the message gives are what was measured against what was asked, in % and mm
    // (a need of 0.9 % instead of 90 % passed the text check: cargo-mutants, session 24).
    let RegisterError::DoesNotFit {
        covered,
        need,
        tol_mm,
        mean_mm,
        max_mm,
        ..
    } = e
    else {
        unreachable!()
    };
    assert_eq!(need, opts.min_covered * 100.0, "{e}");
    assert_eq!(tol_mm, opts.fit_tolerance * 1e3, "{e}");
    assert!((0.0..need).contains(&covered), "{e}");
    assert!(0.0 < mean_mm && mean_mm <= max_mm && max_mm < 1e3, "{e}");
    // An OBJ that does not parse names its line.
    let e = mesh::parse_obj(std::path::Path::new("x.obj"), "v 0 0\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("x.obj: line 1"), "{e}");
}
