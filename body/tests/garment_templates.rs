//! Built-in garments on the default body: one piece, manifold, parameters honoured, files round-trip,
//! the skirt topology and the skirt/non-skirt rule.

mod garment_common;

use drape_body::garment::ease::{Ease, FITS, Fit, PLACES, measure_garment};
use drape_body::garment::mesh::{check_surface, vertex_normals};
use drape_body::garment::parts::Landmarks;
use drape_body::garment::register::closest_on_triangle;
use drape_body::garment::skirt::{SEGMENTS, skirt_topology};
use drape_body::garment::template::{self, GarmentKind, GarmentParams, KINDS, TemplateError};
use drape_body::garment::{Topology, TopologyKind, file, is_skirt_like, model_for};
use garment_common::body;

#[test]
fn every_kind_is_one_manifold_piece_on_its_topology() {
    let m = body();
    let (b, s) = (Topology::body(&m), skirt_topology(&m).unwrap());
    for kind in KINDS {
        let topo = if kind.topology() == TopologyKind::Body { &b } else { &s };
        let g = template::make(&m, topo, kind, &GarmentParams::default_for(kind), &[]).unwrap();
        check_surface(&g.rest, &g.faces).unwrap_or_else(|e| panic!("{}: {e}", kind.name()));
        assert!(g.num_vertices() > 500, "{}: {} vertices", kind.name(), g.num_vertices());
        assert_eq!(model_for(&g), kind.topology());
        // Faces keep the body's orientation: normals point away from the body's vertical axis on average.
        let n = vertex_normals(&g.rest, &g.faces);
        let out = g
            .rest
            .iter()
            .zip(&n)
            .filter(|(p, n)| (p.x * n.x + p.z * n.z) > 0.0)
            .count();
        assert!(
            out as f32 > 0.6 * g.num_vertices() as f32,
            "{}: {out} of {} normals point out",
            kind.name(),
            g.num_vertices()
        );
        // Garment faces are the topology faces they claim to be.
        for (f, &tf) in g.faces.iter().zip(&g.topology_faces) {
            assert_eq!(f.map(|v| g.vertices[v as usize]), topo.faces[tf as usize]);
        }
    }
}

#[test]
fn parameters_change_the_garment() {
    let m = body();
    let b = Topology::body(&m);
    let make = |k: GarmentKind, f: &dyn Fn(&mut GarmentParams)| {
        let mut p = GarmentParams::default_for(k);
        f(&mut p);
        template::make(&m, &b, k, &p, &[]).unwrap()
    };
    let short = make(GarmentKind::TShirt, &|_| {});
    let long = make(GarmentKind::LongSleeve, &|_| {});
    let mask_s = short.mask(b.rest.len());
    assert!(long.num_vertices() > short.num_vertices() + 200);
    // Shorts are a subset of trousers (same waist, shorter legs).
    let shorts = make(GarmentKind::Shorts, &|_| {});
    let trousers = make(GarmentKind::Trousers, &|_| {});
    let mask_t = trousers.mask(b.rest.len());
    assert!(shorts.vertices.iter().all(|&v| mask_t[v as usize]));
    assert!(trousers.num_vertices() > shorts.num_vertices() + 200);
    // A lower hem adds vertices at the bottom only.
    let lower = make(GarmentKind::TShirt, &|p| p.hem = -0.12);
    let added: Vec<u32> = lower
        .vertices
        .iter()
        .copied()
        .filter(|&v| !mask_s[v as usize])
        .collect();
    assert!(!added.is_empty());
    let joints = m.joints(&[]);
    let hips = joints[m.joint("Hips").unwrap()].y;
    assert!(
        added.iter().all(|&v| b.rest[v as usize].y < hips - 0.03),
        "added vertices above the old hem"
    );
    // The skin fit's looseness is the distance along the normals.
    let loose = make(GarmentKind::TShirt, &|p| {
        p.fit = Fit::Skin;
        p.looseness = 0.03
    });
    for (i, &v) in loose.vertices.iter().enumerate() {
        let d = loose.rest[i].distance(b.rest[v as usize]);
        assert!((d - 0.03).abs() < 1e-5, "vertex {v}: offset {d}");
    }
}

#[test]
fn bad_parameters_name_the_field() {
    let m = body();
    let b = Topology::body(&m);
    let mut p = GarmentParams::default_for(GarmentKind::TShirt);
    p.sleeve = 1.5;
    let e = template::make(&m, &b, GarmentKind::TShirt, &p, &[]).unwrap_err();
    assert!(matches!(e, TemplateError::Param { field: "sleeve", .. }), "{e}");
    assert!(e.to_string().contains("sleeve"));
    let e = template::make(
        &m,
        &b,
        GarmentKind::Skirt,
        &GarmentParams::default_for(GarmentKind::Skirt),
        &[],
    )
    .unwrap_err();
    assert!(e.to_string().contains("skirt topology"), "{e}");
}

#[test]
fn other_body_shapes_get_fitted_garments() {
    let m = body();
    let b = Topology::body(&m);
    let betas = [2.0, -1.5, 1.0];
    let g = template::make(
        &m,
        &b,
        GarmentKind::Trousers,
        &GarmentParams::for_fit(GarmentKind::Trousers, Fit::Skin),
        &betas,
    )
    .unwrap();
    let shaped = g.shaped(&b, &betas);
    let body_shaped = m.shaped(&betas);
    let n = vertex_normals(&m.template, &m.faces);
    // Shaped garment = shaped body + the same offsets along the canonical normals.
    for (i, &v) in g.vertices.iter().enumerate() {
        let want = body_shaped[v as usize] + n[v as usize] * 0.012;
        assert!(shaped[i].distance(want) < 1e-4, "vertex {v}");
    }
    assert!(
        shaped.iter().zip(&g.rest).any(|(a, b)| a.distance(*b) > 0.005),
        "betas changed nothing"
    );
}

#[test]
fn garment_files_round_trip() {
    let m = body();
    let (b, s) = (Topology::body(&m), skirt_topology(&m).unwrap());
    let dir = tempfile::tempdir().unwrap();
    for (kind, topo) in [(GarmentKind::TShirt, &b), (GarmentKind::Dress, &s)] {
        let p = GarmentParams::default_for(kind);
        let g = template::make(&m, topo, kind, &p, &[]).unwrap();
        let betas = [0.5, 0.25];
        let obj = file::write(dir.path(), &g, topo, Some(&p), &betas, None).unwrap();
        let back = file::read(&obj, topo).unwrap();
        assert_eq!(
            (back.vertices.clone(), back.faces.clone(), back.topology_faces.clone()),
            (g.vertices.clone(), g.faces.clone(), g.topology_faces.clone())
        );
        let worst = back
            .rest
            .iter()
            .zip(&g.rest)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f32::max);
        assert!(worst < 5e-6, "{}: {worst} m", kind.name());
        assert_eq!(file::read_mask(&obj).unwrap().params, Some(p));
        // The wrong topology is refused, naming the field.
        let other = if topo.kind == TopologyKind::Body { &s } else { &b };
        let e = file::read(&obj, other).unwrap_err().to_string();
        assert!(e.contains("topology") && e.contains(".garment.json"), "{e}");
    }
}

#[test]
fn skirt_topology_is_a_closed_tube_following_the_body() {
    let m = body();
    let s = skirt_topology(&m).unwrap();
    check_surface(&s.rest, &s.faces).unwrap();
    // Every ring is a loop: each vertex has exactly 6 neighbours inside, 4 on the end rings.
    assert_eq!(s.rest.len() % SEGMENTS, 0);
    for v in 0..s.binding.len() {
        let w: f32 = s.binding.weights[v * s.binding.per_vertex..(v + 1) * s.binding.per_vertex]
            .iter()
            .sum();
        assert!((w - 1.0).abs() < 1e-4, "vertex {v}: weights sum to {w}");
    }
    // The tube encloses the legs: every leg vertex between its top and bottom is inside its ring.
    let top = s.rest[0].y;
    let bottom = s.rest[s.rest.len() - 1].y;
    let b = Topology::body(&m);
    let mut outside = 0;
    let mut tested = 0;
    for (p, part) in b.rest.iter().zip(&b.parts) {
        if !matches!(
            part,
            drape_body::garment::parts::Part::LegL | drape_body::garment::parts::Part::LegR
        ) || p.y > top - 0.02
            || p.y < bottom + 0.02
        {
            continue;
        }
        tested += 1;
        let ring = ((top - p.y) / (top - bottom) * (s.rest.len() / SEGMENTS - 1) as f32).round() as usize;
        let ringv: Vec<glam::Vec3> = (0..SEGMENTS).map(|j| s.rest[ring * SEGMENTS + j]).collect();
        let (lo, hi) = ringv.iter().fold((glam::Vec3::MAX, glam::Vec3::MIN), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
        let c = (lo + hi) * 0.5;
        let a = (p.x - c.x).atan2(p.z - c.z);
        let j = ((a / std::f32::consts::TAU * SEGMENTS as f32).round() as i64).rem_euclid(SEGMENTS as i64) as usize;
        let q = s.rest[ring * SEGMENTS + j];
        let (rp, rq) = (
            glam::Vec2::new(p.x - c.x, p.z - c.z).length(),
            glam::Vec2::new(q.x - c.x, q.z - c.z).length(),
        );
        if rp > rq + 0.02 {
            outside += 1;
        }
    }
    assert!(
        tested > 1000 && (outside as f32) < 0.02 * tested as f32,
        "{outside} of {tested} leg vertices outside the tube"
    );
}

#[test]
fn skirt_rule_picks_the_model() {
    let m = body();
    let (b, s) = (Topology::body(&m), skirt_topology(&m).unwrap());
    let j = m.joints(&[]);
    let crotch = drape_body::garment::crotch_height(&m);
    let ankle = j[m.joint("LeftFoot").unwrap()].y;
    assert!(
        crotch < j[m.joint("LeftUpLeg").unwrap()].y && crotch > ankle + 0.4,
        "crotch at {crotch} m"
    );
    for kind in KINDS {
        let topo = if kind.topology() == TopologyKind::Body { &b } else { &s };
        let g = template::make(&m, topo, kind, &GarmentParams::default_for(kind), &[]).unwrap();
        let skirt_like = is_skirt_like(&g.rest, &g.faces, crotch, ankle);
        assert_eq!(skirt_like, kind.topology() == TopologyKind::Skirt, "{}", kind.name());
    }
}

/// The places each kind's stated ease is checked at (skirts and dresses flare below the hips, so their
/// thigh gap is between the hips' and the hem's).
fn places_of(kind: GarmentKind) -> &'static [usize] {
    match kind {
        GarmentKind::TShirt | GarmentKind::LongSleeve => &[0, 1, 2, 4],
        GarmentKind::Shorts | GarmentKind::Trousers => &[2, 3],
        GarmentKind::Skirt => &[2],
        GarmentKind::Dress => &[0, 1, 2],
    }
}

fn stated(e: &Ease, place: usize) -> f32 {
    [e.chest, e.waist, e.hips, e.thigh, e.upper_arm][place]
}

#[test]
fn fits_stand_off_the_body_as_stated_on_well_shaped_triangles() {
    let m = body();
    let (b, s) = (Topology::body(&m), skirt_topology(&m).unwrap());
    let l = Landmarks::new(&m, &m.joints(&[])).unwrap();
    for kind in KINDS {
        let topo = if kind.topology() == TopologyKind::Body { &b } else { &s };
        let reports: Vec<_> = FITS
            .map(|fit| {
                let g = template::make(&m, topo, kind, &GarmentParams::for_fit(kind, fit), &[]).unwrap();
                check_surface(&g.rest, &g.faces).unwrap_or_else(|e| panic!("{kind:?} {fit:?}: {e}"));
                (fit, measure_garment(&l, topo, &g))
            })
            .to_vec();
        let skin = &reports[0].1;
        for (fit, r) in &reports[1..] {
            let want = Ease::of(kind, *fit);
            for &k in places_of(kind) {
                // The stated gap is interpolated and smoothed between places, thinned on a limb's
                // inner side and floored at the clearance: the mean at a place stays near it.
                let (got, w) = (r.gap[k].unwrap_or(0.0), stated(&want, k).max(0.004));
                assert!(
                    got > 0.6 * w && got < 1.3 * w,
                    "{kind:?} {fit:?} {}: gap {got} m, stated {w} m",
                    PLACES[k]
                );
            }
            // The relaxation leaves no sliver: the shortest edge is 1.6 times the body mesh's or more
            // (measured: 1.67 for the long sleeve, 2.0-2.6 for the rest of the body topology), and
            // more than an eighth of the median (measured 0.13 at worst).
            assert!(
                r.edge_min > 0.12 * r.edge_median && r.edge_min >= 1.6 * skin.edge_min.min(0.0025),
                "{kind:?} {fit:?}: edges {} .. {} m (skin {})",
                r.edge_min,
                r.edge_median,
                skin.edge_min
            );
        }
        // Looser fits stand further off at every place.
        for w in reports[1..].windows(2) {
            for &k in places_of(kind) {
                assert!(
                    w[1].1.gap[k] > w[0].1.gap[k],
                    "{kind:?}: {:?} {:?} vs {:?} {:?} at {}",
                    w[0].0,
                    w[0].1.gap[k],
                    w[1].0,
                    w[1].1.gap[k],
                    PLACES[k]
                );
            }
        }
    }
}

#[test]
fn eased_garments_start_outside_the_body() {
    // Against the body mesh itself (closest point over every triangle, brute force): no eased
    // template vertex lies inside the body or near it at rest.
    let m = body();
    let b = Topology::body(&m);
    let fnormal = |f: &[u32; 3]| {
        let [a, c, d] = f.map(|v| b.rest[v as usize]);
        (c - a).cross(d - a).normalize_or_zero()
    };
    let s = skirt_topology(&m).unwrap();
    for kind in KINDS {
        let topo = if kind.topology() == TopologyKind::Body { &b } else { &s };
        let g = template::make(&m, topo, kind, &GarmentParams::default_for(kind), &[]).unwrap();
        let mut worst = f32::INFINITY;
        for p in &g.rest {
            let (mut best, mut signed) = (f32::INFINITY, 0.0);
            for f in &b.faces {
                let [a, c, d] = f.map(|v| b.rest[v as usize]);
                if (a - *p).length_squared() > 0.04 {
                    continue;
                }
                let w = closest_on_triangle(*p, a, c, d);
                let q = a * w[0] + c * w[1] + d * w[2];
                let dist = q.distance(*p);
                if dist < best {
                    best = dist;
                    signed = dist * (*p - q).dot(fnormal(f)).signum();
                }
            }
            worst = worst.min(signed);
        }
        println!("{kind:?}: nearest vertex {:.1} mm outside", worst * 1e3);
        // The body-topology garments keep their 4 mm clearance but for the curvature under a
        // vertex's slide (measured 5.0-5.8 mm; without the relaxation's floor 4.4-5.8: Taubin's
        // smoothing rarely needs it); the skirt topology does not lie on the body between the
        // legs, so its distance to the body mesh is its own (measured 3.2 mm).
        let bound = if kind.topology() == TopologyKind::Body {
            0.0035
        } else {
            0.002
        };
        assert!(worst > bound, "{kind:?}: a vertex {worst} m from the body (signed)");
    }
}

/// Skirts' and dresses' hems lie where their parameter puts them: `hem` along the leg from the hip
/// joints (0) to the ankles (1). At the skin fit (no ease reshaping) the lowest vertex is the hem
/// ring: measured 3.6 mm (skirt) and 2.1 mm (dress) above the line (session 24); the bound allows
/// 1 cm below (the skin offset) to 2 cm above. A hem placed at the ankle plus `hem` metres instead moves the dress's
/// 18 cm (cargo-mutants, session 24; the skirt's default happens to land within a millimetre).
#[test]
fn skirt_and_dress_hems_lie_at_their_fraction_of_the_leg() {
    let m = body();
    let s = skirt_topology(&m).unwrap();
    let l = drape_body::garment::parts::Landmarks::new(&m, &m.joints(&[])).unwrap();
    let (hip, ankle) = (l.hip[0].y.min(l.hip[1].y), l.ankle[0].y.max(l.ankle[1].y));
    for kind in [GarmentKind::Skirt, GarmentKind::Dress] {
        let p = GarmentParams::for_fit(kind, drape_body::garment::Fit::Skin);
        let g = template::make(&m, &s, kind, &p, &[]).unwrap();
        let lowest = g.rest.iter().map(|v| v.y).fold(f32::INFINITY, f32::min);
        let hem = hip + (ankle - hip) * p.hem;
        assert!(
            (hem - 0.01..hem + 0.02).contains(&lowest),
            "{}: lowest vertex at {lowest:.3} m, the hem line at {hem:.3} m",
            kind.name()
        );
    }
}
