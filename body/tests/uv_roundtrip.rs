//! The UV atlas and mesh → UV → mesh round trips of every built-in garment at every pyramid resolution.

mod garment_common;

use drape_body::garment::skirt::skirt_topology;
use drape_body::garment::template::{self, GarmentParams, KINDS};
use drape_body::garment::{Topology, TopologyKind};
use drape_body::uv::atlas::{HALF, HEIGHT, NO_HALF, WIDTH};
use drape_body::uv::reconstruct::{bilinear, roundtrip};
use drape_body::uv::{RasterPlan, UvAtlas, UvImage, encode, resample};
use glam::{Vec2, Vec3};

/// Pixels of the 512 × 256 grid (sampled off-centre, so no sample lies on an edge) that more than one
/// face of the atlas covers, and the number covered at all: an overlap check independent of
/// `AtlasMetrics`' rasteriser.
fn overlaps(a: &UvAtlas, faces: &[[u32; 3]]) -> (usize, usize) {
    let mut hits = vec![0u8; HEIGHT * WIDTH];
    for (f, tri) in faces.iter().enumerate() {
        let h = a.face_half[f];
        if h == NO_HALF {
            continue;
        }
        let p = tri.map(|v| a.corner_px(h, v, HEIGHT, WIDTH));
        let (lo, hi) = (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]));
        for y in lo.y.floor().max(0.0) as usize..(hi.y.ceil() as usize).min(HEIGHT) {
            for x in lo.x.floor().max(0.0) as usize..(hi.x.ceil() as usize).min(WIDTH) {
                let c = Vec2::new(x as f32 + 0.5123, y as f32 + 0.4871);
                let s = |a: Vec2, b: Vec2| (b - a).perp_dot(c - a);
                let (d0, d1, d2) = (s(p[0], p[1]), s(p[1], p[2]), s(p[2], p[0]));
                if (d0 >= 0.0 && d1 >= 0.0 && d2 >= 0.0) || (d0 <= 0.0 && d1 <= 0.0 && d2 <= 0.0) {
                    hits[y * WIDTH + x] = hits[y * WIDTH + x].saturating_add(1);
                }
            }
        }
    }
    (
        hits.iter().filter(|&&n| n > 1).count(),
        hits.iter().filter(|&&n| n > 0).count(),
    )
}

#[test]
fn atlases_are_fold_free_and_cover_the_halves() {
    let m = garment_common::body();
    for topo in [Topology::body(&m), skirt_topology(&m).unwrap()] {
        let a = UvAtlas::build(&m, &topo).unwrap();
        let x = a.metrics(&topo.rest, &topo.faces);
        println!("{:?}: {x:?}", topo.kind);
        // Fold-free: every face keeps the orientation it has seen from outside (rows grow downward, so
        // counter-clockwise from outside is a negative signed area in (column, row)).
        for (f, tri) in topo.faces.iter().enumerate() {
            let h = a.face_half[f];
            if h != NO_HALF {
                let p = tri.map(|v| a.corner_px(h, v, HEIGHT, WIDTH));
                assert!(
                    (p[1] - p[0]).perp_dot(p[2] - p[0]) < 0.0,
                    "{:?} face {f} folded: {p:?}",
                    topo.kind
                );
            }
        }
        assert_eq!(x.folded_faces, 0, "{:?}", topo.kind);
        // No overlaps, by the metrics' rasteriser and by an independent one.
        assert_eq!(x.overlap_pixels, 0, "{:?}", topo.kind);
        let (over, covered) = overlaps(&a, &topo.faces);
        assert_eq!(over, 0, "{:?}: {over} pixels covered twice", topo.kind);
        // Coverage: the charts fill their squares but the 2-pixel margin (the old projected layout used
        // 32 %).
        assert!(x.pixels_used > 0.92, "{:?}: {}", topo.kind, x.pixels_used);
        assert!(
            (covered as f32 / (HEIGHT * WIDTH) as f32 - x.pixels_used).abs() < 0.01,
            "{:?}: {covered} pixels vs {}",
            topo.kind,
            x.pixels_used
        );
        // Distortion: σ₁/σ₂ at most 12 anywhere (the old layout had 246), 3 on average; no face shrunk
        // to under 5 % of the median face's scale.
        assert!(x.worst_anisotropy < 12.0, "{:?}: {}", topo.kind, x.worst_anisotropy);
        assert!(x.p99_anisotropy < 7.0, "{:?}: {}", topo.kind, x.p99_anisotropy);
        assert!(x.mean_anisotropy < 3.0, "{:?}: {}", topo.kind, x.mean_anisotropy);
        assert!(x.area_scale_min > 0.05, "{:?}: {}", topo.kind, x.area_scale_min);
        assert_eq!(x.vertices_without_uv, 0);
        // Front faces land in the top half, back faces in the bottom half, all inside the image.
        for (f, tri) in topo.faces.iter().enumerate() {
            let h = a.face_half[f];
            if h == NO_HALF {
                continue;
            }
            for &v in tri {
                let p = a.corner_px(h, v, HEIGHT, WIDTH);
                assert!(
                    p.x >= 0.0
                        && p.x <= WIDTH as f32
                        && p.y >= (h as usize * HALF) as f32
                        && p.y <= ((h as usize + 1) * HALF) as f32,
                    "face {f} vertex {v}: {p}"
                );
            }
        }
        // Both halves are used, and head/hands/feet are out (body topology).
        assert!(a.face_half.contains(&0) && a.face_half.contains(&1));
        if topo.kind == TopologyKind::Body {
            for (f, tri) in topo.faces.iter().enumerate() {
                if tri.iter().any(|&v| !topo.parts[v as usize].in_atlas()) {
                    assert_eq!(a.face_half[f], NO_HALF);
                }
            }
        }
        // The front is seen from the front (the body's left, +x, on the image's right), the back from
        // behind (mirrored).
        let mean_col = |h: u8, left: bool| {
            let v: Vec<f32> = (0..topo.rest.len())
                .filter(|&v| {
                    a.uv[h as usize][v].is_finite() && (topo.rest[v].x > 0.05) == left && topo.rest[v].x.abs() > 0.05
                })
                .map(|v| a.uv[h as usize][v].x)
                .collect();
            v.iter().sum::<f32>() / v.len() as f32
        };
        assert!(mean_col(0, true) > mean_col(0, false) && mean_col(1, true) < mean_col(1, false));
        // The stored form round-trips.
        // (NaN marks "no UV", so compare the bytes, not the floats.)
        let bytes = a.to_bytes();
        assert!(UvAtlas::from_bytes(&bytes).is_some_and(|b| b.to_bytes() == bytes && b.face_half == a.face_half));
        assert!(UvAtlas::from_bytes(&a.to_bytes()[..100]).is_none());
    }
}

/// The committed `samples/atlas/*.uvatlas` are this code's atlases of the default body (regenerate with
/// `--test uv_atlas_samples -- --ignored`).
#[test]
fn the_stored_atlases_are_the_built_ones() {
    if std::env::var_os("DRAPE_TEST_BODY").is_some() {
        return;
    }
    let m = garment_common::body();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../samples/atlas");
    for topo in [Topology::body(&m), skirt_topology(&m).unwrap()] {
        let built = UvAtlas::build(&m, &topo).unwrap();
        let path = root.join(format!("{}.uvatlas", topo.kind.name()));
        let stored = UvAtlas::from_bytes(&std::fs::read(&path).unwrap()).expect("an atlas file");
        assert_eq!(stored.topology, built.topology);
        assert_eq!(stored.face_half, built.face_half, "{}", path.display());
        for h in 0..2 {
            for (s, b) in stored.uv[h].iter().zip(&built.uv[h]) {
                // A hundredth of a pixel: the same layout, up to floating-point differences between machines.
                let same = (s.is_nan() && b.is_nan())
                    || ((s.x - b.x).abs() * WIDTH as f32) < 0.01 && ((s.y - b.y).abs() * HEIGHT as f32) < 0.01;
                assert!(same, "{}: {s} vs {b}", path.display());
            }
        }
    }
}

#[test]
fn every_builtin_garment_round_trips_well_under_a_millimetre() {
    let m = garment_common::body();
    let (b, s) = (Topology::body(&m), skirt_topology(&m).unwrap());
    let (ab, as_) = (UvAtlas::build(&m, &b).unwrap(), UvAtlas::build(&m, &s).unwrap());
    for kind in KINDS {
        let (topo, atlas) = if kind.topology() == TopologyKind::Body {
            (&b, &ab)
        } else {
            (&s, &as_)
        };
        let g = template::make(&m, topo, kind, &GarmentParams::default_for(kind), &[]).unwrap();
        let rt = roundtrip(atlas, &g, &g.rest);
        for r in &rt {
            println!(
                "{:<12} {}x{}: bilinear {:.3}/{:.2} mm, least squares {:.3}/{:.2} mm",
                kind.name(),
                r.height,
                r.width,
                r.bilinear_mean * 1e3,
                r.bilinear_max * 1e3,
                r.lsq_mean * 1e3,
                r.lsq_max * 1e3
            );
        }
        // 512 × 256: least squares is exact but for vertices no pixel centre sees (the dense nipple
        // patches of the body mesh), bilinear reads are within a few millimetres everywhere (the old
        // layout's crotch and armpit slivers gave 10–25 mm). The eased templates' vertices slid within
        // the surface when their triangles were relaxed (`garment::ease`), so the atlas, which keeps
        // each vertex at its body vertex's place, interpolates a less even field: the bilinear means
        // of the body-topology garments doubled against the skin-tight templates (0.43 against 0.24 mm
        // at 512 × 256, 1.04 against 0.61 at 256 × 128 for the trousers; the skirts' fell), and the
        // bounds are the measured worst with about 30 % to spare.
        let full = &rt[0];
        assert_eq!((full.height, full.width), (512, 256));
        assert!(full.lsq_mean < 5e-5, "{}: {} mm", kind.name(), full.lsq_mean * 1e3);
        assert!(full.lsq_max < 6.5e-3, "{}: {} mm", kind.name(), full.lsq_max * 1e3);
        assert!(
            full.bilinear_mean < 5.8e-4,
            "{}: {} mm",
            kind.name(),
            full.bilinear_mean * 1e3
        );
        assert!(
            full.bilinear_max < 7e-3,
            "{}: {} mm",
            kind.name(),
            full.bilinear_max * 1e3
        );
        // Lower resolutions lose detail, each more than the one above (measured worst: 1.04, 2.17,
        // 4.69 mm mean, the trousers).
        let bounds = [1.4e-3, 2.9e-3, 6.2e-3];
        for (r, bound) in rt[1..].iter().zip(bounds) {
            assert!(
                r.bilinear_mean < bound,
                "{} {}x{}: {:?}",
                kind.name(),
                r.height,
                r.width,
                r
            );
        }
        for w in rt.windows(2) {
            assert!(w[1].bilinear_mean > w[0].bilinear_mean, "{}: {:?}", kind.name(), w);
        }
        assert!(rt[3].bilinear_mean > full.lsq_mean);
    }
}

#[test]
fn linear_fields_rasterise_exactly_and_masks_have_no_holes() {
    let m = garment_common::body();
    let b = Topology::body(&m);
    let a = UvAtlas::build(&m, &b).unwrap();
    let kind = template::GarmentKind::LongSleeve;
    let g = template::make(&m, &b, kind, &GarmentParams::default_for(kind), &[]).unwrap();
    let plan = RasterPlan::new(&a, &g, HEIGHT, WIDTH);
    // A field linear in the UV (its pixel coordinates) is reproduced exactly by barycentric interpolation:
    // each interior pixel's value is its own centre.
    let vals: Vec<f32> = plan
        .vertex_px
        .iter()
        .flat_map(|uv| {
            if uv[0].is_finite() {
                [uv[0].x, uv[0].y, 0.0]
            } else {
                [f32::NAN; 3]
            }
        })
        .collect();
    let img = plan.rasterize(&vals, 3);
    let mut checked = 0;
    for t in &plan.taps {
        if t.bary.iter().any(|w| *w < 0.0) || (t.pixel as usize / WIDTH) >= HALF {
            continue;
        }
        let want = (
            (t.pixel as usize % WIDTH) as f32 + 0.5,
            (t.pixel as usize / WIDTH) as f32 + 0.5,
        );
        let got = img.px(t.pixel as usize / WIDTH, t.pixel as usize % WIDTH);
        assert!(
            (got[0] - want.0).abs() < 1e-3 && (got[1] - want.1).abs() < 1e-3,
            "pixel {}: {got:?} for its centre {want:?}",
            t.pixel
        );
        checked += 1;
    }
    // Every front pixel inside a face (the extended ones: every_pixel_weights_its_face_corners...).
    assert!(checked > 30_000, "{checked}");
    // No background pixel is enclosed by the mask in either half (holes were inpainted into it).
    assert!(plan.taps.len() + plan.holes.len() == img.mask.iter().filter(|m| **m > 0.0).count());
    let posn: Vec<f32> = g.rest.iter().flat_map(|p| p.to_array()).collect();
    let img = plan.rasterize(&posn, 3);
    for &h in &plan.holes {
        let p = img.px(h as usize / WIDTH, h as usize % WIDTH);
        assert!(
            p.iter().all(|x| x.is_finite()) && Vec3::from_slice(p).length() > 0.1,
            "hole {h} not filled"
        );
    }
    // Outside the mask everything is 0.
    for (i, mk) in img.mask.iter().enumerate() {
        if *mk == 0.0 {
            assert!(img.data[i * 3..i * 3 + 3].iter().all(|v| *v == 0.0));
        }
    }
}

#[test]
fn downscaled_images_keep_the_halves_apart_and_reconstruct() {
    let m = garment_common::body();
    let b = Topology::body(&m);
    let a = UvAtlas::build(&m, &b).unwrap();
    let g = template::make(
        &m,
        &b,
        template::GarmentKind::Trousers,
        &GarmentParams::default_for(template::GarmentKind::Trousers),
        &[],
    )
    .unwrap();
    let vals: Vec<f32> = g.rest.iter().flat_map(|p| p.to_array()).collect();
    let full = RasterPlan::new(&a, &g, HEIGHT, WIDTH).rasterize(&vals, 3);
    for &(h, w) in &UvImage::LEVELS[1..] {
        let d = resample::downscale(&full, h, w);
        assert_eq!((d.height, d.width, d.data.len()), (h, w, h * w * 3));
        assert!(d.data.iter().all(|v| v.is_finite()));
        // The mask shrinks with the image: about the same fraction of the image.
        let frac = |img: &UvImage| img.mask.iter().sum::<f32>() / img.mask.len() as f32;
        assert!(
            (frac(&d) - frac(&full)).abs() < 0.5 * frac(&full) + 0.01,
            "{h}x{w}: {} vs {}",
            frac(&d),
            frac(&full)
        );
        let plan = RasterPlan::new(&a, &g, h, w);
        let rec = bilinear(&plan, &d);
        assert!(rec.iter().all(|v| v.is_finite()), "{h}x{w}: a vertex could not be read");
    }
}

#[test]
fn a_frame_encodes_into_four_masked_images() {
    let m = garment_common::body();
    let b = Topology::body(&m);
    let a = UvAtlas::build(&m, &b).unwrap();
    let g = template::make(
        &m,
        &b,
        template::GarmentKind::TShirt,
        &GarmentParams::default_for(template::GarmentKind::TShirt),
        &[],
    )
    .unwrap();
    let mut pose = drape_body::BodyPose::rest(m.num_joints());
    pose.rotations[m.joint("LeftArm").unwrap()] = glam::Quat::from_rotation_z(0.6);
    pose.rotations[0] = glam::Quat::from_rotation_y(1.0);
    pose.trans = Vec3::new(0.3, 0.1, -2.0);
    let enc = encode::encode_frame(&m, &b, &a, &g, &[], &pose, None);
    let names: Vec<&str> = enc.images.iter().map(|x| x.0).collect();
    assert_eq!(
        names,
        ["garment_unposed", "garment_template", "body_posed", "garment_normals"]
    );
    for (name, img) in &enc.images {
        assert_eq!((img.height, img.width, img.channels), (512, 256, 3), "{name}");
    }
    // Unposing the skinned template gives the template back: the two images agree.
    let (u, t) = (&enc.images[0].1, &enc.images[1].1);
    let worst = u
        .data
        .iter()
        .zip(&t.data)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(worst < 1e-4, "{worst} m");
    // Normals are unit length inside the mask (up to interpolation between neighbours).
    let n = &enc.images[3].1;
    let unit = (0..512 * 256)
        .filter(|&i| n.mask[i] > 0.0)
        .map(|i| Vec3::from_slice(&n.data[i * 3..i * 3 + 3]).length())
        .filter(|l| (*l - 1.0).abs() < 0.1)
        .count();
    assert!(unit as f32 > 0.95 * n.mask.iter().sum::<f32>());
    // The body image covers more than the garment.
    assert!(enc.images[2].1.mask.iter().sum::<f32>() > u.mask.iter().sum::<f32>() * 1.5);
}

/// Every pixel's barycentric weights, inside a face or extended past its edge, are the affine
/// coordinates of the pixel's centre in that face's corner positions (taken from the atlas, not
/// from the plan): so any field linear in the UV is reproduced exactly, at every pixel of both
/// halves, at the atlas resolution and a pyramid level's. No pixel is skipped: a wrong weight on any
/// one fails this.
#[test]
fn every_pixel_weights_its_face_corners_to_its_own_centre() {
    let m = garment_common::body();
    let body = Topology::body(&m);
    let skirt = skirt_topology(&m).unwrap();
    for kind in [
        template::GarmentKind::LongSleeve,
        template::GarmentKind::Trousers,
        template::GarmentKind::Dress,
    ] {
        let topo = if kind.topology() == TopologyKind::Skirt {
            &skirt
        } else {
            &body
        };
        let a = UvAtlas::build(&m, topo).unwrap();
        let g = template::make(&m, topo, kind, &GarmentParams::default_for(kind), &[]).unwrap();
        for (h, w) in [(HEIGHT, WIDTH), (HEIGHT / 4, WIDTH / 4)] {
            let plan = RasterPlan::new(&a, &g, h, w);
            let half_rows = h / 2;
            let (mut worst, mut worst_sum) = (0.0f32, 0.0f32);
            for t in &plan.taps {
                let (y, x) = (t.pixel as usize / w, t.pixel as usize % w);
                let half = (y / half_rows) as u8;
                let corner = |k: usize| a.corner_px(half, g.vertices[t.verts[k] as usize], h, w);
                let at: Vec2 = (0..3).map(|k| corner(k) * t.bary[k]).sum();
                let centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                worst = worst.max(at.distance(centre));
                worst_sum = worst_sum.max((t.bary.iter().sum::<f32>() - 1.0).abs());
            }
            println!(
                "{} at {h}x{w}: {} pixels, worst {worst:.2e} px, weights sum to 1 within {worst_sum:.1e}",
                kind.name(),
                plan.taps.len()
            );
            assert!(
                worst < 1e-3 && worst_sum < 1e-5,
                "{} at {h}x{w}: {worst} px, {worst_sum}",
                kind.name()
            );
        }
    }
}
