//! `drape garment fit` against independent references: a built-in garment made on our body, moved into
//! a known transform (centimetres, Z up, facing −Z, T-pose by the body's own skinning, 6 % larger),
//! written as an OBJ and fitted back, must come back to the garment made directly on the body.

use std::path::Path;

use drape_body::BodyModel;
use drape_body::default_body::default_body;
use drape_body::garment::foreign::surface::BodySurface;
use drape_body::garment::foreign::{self, PoseChoice};
use drape_body::garment::parts::Landmarks;
use drape_body::garment::register::TriangleGrid;
use drape_body::garment::{Garment, GarmentKind, GarmentParams, Topology, TopologyKind, skirt, template};
use drape_body::skin::BodyPose;
use drape_body::unpose::GarmentFrame;
use drape_sim::fit::{FitOptions, fit};
use glam::{Quat, Vec3};

/// The fixture's transform, stated once: what the fit must undo.
const SCALE: f32 = 1.06;
const OFFSET_M: Vec3 = Vec3::new(0.3, -0.2, 0.5);

fn topology(model: &BodyModel, kind: GarmentKind) -> Topology {
    match kind.topology() {
        TopologyKind::Body => Topology::body(model),
        TopologyKind::Skirt => skirt::skirt_topology(model).unwrap(),
    }
}

/// Both upper arms raised to horizontal in the frontal plane (a rotation about Z by each arm's angle
/// below horizontal, from the joints): the T-pose of CLOTH3D and SMPL pipelines.
fn t_pose(model: &BodyModel) -> BodyPose {
    let l = Landmarks::new(model, &model.joints(&[])).unwrap();
    let mut pose = BodyPose::rest(model.num_joints());
    for (s, name) in [(0, "LeftArm"), (1, "RightArm")] {
        let d = l.elbow[s] - l.shoulder[s];
        let below = (-d.y).atan2(d.x.abs());
        // Left arm (+x) goes up by turning +Z, the right one by −Z.
        let q = Quat::from_rotation_z(if d.x > 0.0 { below } else { -below });
        pose.rotations[model.joint(name).unwrap()] = q;
    }
    pose
}

/// The garment in the fixture's transform: T-pose (posed by the garment's own binding), then turned to
/// face −Z, 6 % larger, moved, Z up, centimetres.
fn transformed(model: &BodyModel, topo: &Topology, g: &Garment, scale: f32) -> Vec<Vec3> {
    let binding = topo.binding.subset(&g.vertices);
    let posed = GarmentFrame::new(model, &binding, &[], &t_pose(model)).skin(&g.rest);
    posed
        .iter()
        .map(|&p| {
            let p = Quat::from_rotation_y(std::f32::consts::PI) * p * scale + OFFSET_M;
            Vec3::new(p.x, -p.z, p.y) * 100.0
        })
        .collect()
}

fn write_obj(path: &Path, v: &[Vec3], f: &[[u32; 3]]) {
    drape_body::obj::write_obj(path, v, f, "fixture").unwrap();
}

/// Mean distance from the vertices of `a` to the surface of `b`, metres (capped at 10 cm).
fn one_way(a: &[Vec3], b: &[Vec3], bf: &[[u32; 3]]) -> f32 {
    let grid = TriangleGrid::new(b, bf, 0.1);
    a.iter()
        .map(|p| grid.closest(*p, 0.1).map_or(0.1, |h| h.2))
        .sum::<f32>()
        / a.len() as f32
}

struct Outcome {
    chamfer_mm: f32,
    inside: usize,
    scale: f32,
    report: String,
}

/// How the fit learns the garment's size.
#[derive(Clone, Copy, PartialEq)]
enum Size {
    /// `allow_scale` (unless the garment is at our size, when the size is left alone).
    Fitted,
    /// `avatar_height`: our body's height times the garment's scale.
    Given,
}

/// The rest body's height, soles to crown, metres (computed here, not by the code under test).
fn height(model: &BodyModel) -> f32 {
    let ys: Vec<f32> = model.template.iter().map(|p| p.y).collect();
    ys.iter().copied().fold(f32::MIN, f32::max) - ys.iter().copied().fold(f32::MAX, f32::min)
}

fn fit_back(kind: GarmentKind, scale: f32, size: Size) -> Outcome {
    let model = default_body().unwrap();
    let topo = topology(&model, kind);
    let g = template::make(&model, &topo, kind, &GarmentParams::default_for(kind), &[]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(format!("{}-cm-zup.obj", kind.name()));
    write_obj(&path, &transformed(&model, &topo, &g, scale), &g.faces);
    let mesh = foreign::read::read(&path).unwrap();
    let opts = FitOptions {
        allow_scale: size == Size::Fitted && scale != 1.0,
        avatar_height: (size == Size::Given).then(|| height(&model) * scale),
        pose: PoseChoice::Auto,
        ..FitOptions::default()
    };
    let out = fit(&model, &mesh, kind.name(), &opts, &mut |_| {}).unwrap();
    let r = &out.registration.garment;
    let chamfer = 0.5 * (one_way(&r.rest, &g.rest, &g.faces) + one_way(&g.rest, &r.rest, &r.faces));
    let body = BodySurface::new(&model.template, &model.faces, 0.05);
    let inside = r
        .rest
        .iter()
        .filter(|p| body.closest(**p).is_some_and(|h| h.distance < 0.0))
        .count();
    // How clearly the facing was chosen (the best other facing's gap unevenness less the chosen one's):
    // 12.6-20.9 mm for these garments; a margin near 0 or in metres is a broken report.
    let m = out.report.facing_margin_mm;
    assert!((5.0..40.0).contains(&m), "facing margin {m} mm");
    Outcome {
        chamfer_mm: chamfer * 1e3,
        inside,
        scale: out.report.scale,
        report: serde_json::to_string_pretty(&out.report).unwrap(),
    }
}

#[test]
fn a_t_shirt_in_centimetres_z_up_facing_back_in_t_pose_comes_back() {
    let o = fit_back(GarmentKind::TShirt, SCALE, Size::Fitted);
    eprintln!("{}\nchamfer {:.2} mm, inside {}", o.report, o.chamfer_mm, o.inside);
    assert!(
        (o.scale * SCALE - 1.0).abs() < 0.02,
        "scale {} for a garment {SCALE}× larger",
        o.scale
    );
    assert!(
        o.chamfer_mm < 5.0,
        "mean distance to the original {:.2} mm",
        o.chamfer_mm
    );
    assert_eq!(o.inside, 0);
}

#[test]
fn trousers_come_back() {
    let o = fit_back(GarmentKind::Trousers, SCALE, Size::Fitted);
    eprintln!("{}\nchamfer {:.2} mm, inside {}", o.report, o.chamfer_mm, o.inside);
    assert!(
        (o.scale * SCALE - 1.0).abs() < 0.02,
        "scale {} for a garment {SCALE}× larger",
        o.scale
    );
    assert!(
        o.chamfer_mm < 5.0,
        "mean distance to the original {:.2} mm",
        o.chamfer_mm
    );
    assert_eq!(o.inside, 0);
}

#[test]
fn a_dress_made_on_a_taller_avatar_comes_back_on_the_skirt_topology() {
    // Its size from the avatar's height: the fitted size's contact rule does not hold for a strapless
    // dress (module doc of `foreign::place`: it rests at its chest ease, not at 7 mm; fitted, it comes
    // out 0.878 for 0.943 and 10.5 mm off), so the user says what it was made for.
    let o = fit_back(GarmentKind::Dress, SCALE, Size::Given);
    eprintln!("{}\nchamfer {:.2} mm, inside {}", o.report, o.chamfer_mm, o.inside);
    assert!(
        (o.scale * SCALE - 1.0).abs() < 1e-4,
        "scale {} for an avatar {SCALE}× taller",
        o.scale
    );
    assert!(o.report.contains(r#""topology": "skirt""#), "{}", o.report);
    assert!(
        o.chamfer_mm < 5.0,
        "mean distance to the original {:.2} mm",
        o.chamfer_mm
    );
    assert_eq!(o.inside, 0);
}

#[test]
fn the_body_height_is_soles_to_crown_wherever_the_body_stands() {
    // The default body stands on y = 0; a user's body (--body) need not.
    let mut model = default_body().unwrap();
    let h = height(&model);
    assert!((1.5..1.9).contains(&h), "default body {h} m tall");
    assert!((drape_sim::fit::body_height(&model) - h).abs() < 1e-6);
    model.template.iter_mut().for_each(|p| p.y += 0.5);
    assert!((drape_sim::fit::body_height(&model) - h).abs() < 1e-5);
}
