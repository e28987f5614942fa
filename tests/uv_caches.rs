//! UVs end to end: a garment OBJ's own texture coordinates reach the USD (`primvars:st`, checked with
//! usd-core) and the GLB (TEXCOORD_0 with a material that samples it, checked with the Khronos validator)
//! unchanged, corner by corner; a raw OBJ's UVs are carried through registration; the built-in garments
//! ship with a texturing layout.

mod common;

use common::{drape, motion, ok, repo, validator};
use drape_stages::body::default_body::default_body;
use drape_stages::body::garment::file;
use drape_stages::body::garment::mesh::read_obj_mesh;
use drape_stages::garment::{BodyAssets, GarmentSpec};

#[test]
fn a_garments_own_uvs_reach_usd_and_glb_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let garment = repo().join("samples/garments/shorts.obj");
    ok(drape()
        .args(["--quiet", "run", "--baseline", "--with-body", "--frames", "0..4"])
        .arg("--garment")
        .arg(&garment)
        .arg("--motion")
        .arg(motion("walk"))
        .arg("--out")
        .arg(d.join("w.usda"))
        .arg("--out")
        .arg(d.join("w.glb")));
    let report = validator("uv_check.py", &[&garment, &d.join("w.usda"), &d.join("w.glb")]);
    assert!(report.contains("\"usd_st_max_error\": 0.0"), "{report}");
    let v = validator("gltf_check.cjs", &[&d.join("w.glb")]);
    let v: serde_json::Value = serde_json::from_str(&v).unwrap();
    // No UNUSED_OBJECT (the UVs are sampled) and nothing else either.
    assert_eq!(
        (&v["numErrors"], &v["numWarnings"], &v["numInfos"]),
        (&0.into(), &0.into(), &0.into()),
        "{v}"
    );
}

/// The built-in garments' OBJs carry a layout for every face, inside the unit square.
#[test]
fn built_in_garments_ship_with_uvs() {
    for kind in ["t-shirt", "long-sleeve", "shorts", "trousers", "skirt", "dress"] {
        let m = read_obj_mesh(&repo().join(format!("samples/garments/{kind}.obj"))).unwrap();
        let uv = m.uv.unwrap_or_else(|| panic!("{kind}: no UVs"));
        assert_eq!(uv.indices.len(), 3 * m.faces.len(), "{kind}");
        assert!(
            uv.values
                .iter()
                .all(|t| t.min_element() >= 0.0 && t.max_element() <= 1.0),
            "{kind}"
        );
        // Texture space is used, not a sliver of it: the pieces' boxes cover most of the square.
        let (lo, hi) = uv
            .values
            .iter()
            .fold((glam::Vec2::ONE, glam::Vec2::ZERO), |(l, h), t| (l.min(*t), h.max(*t)));
        let area = (hi - lo).x * (hi - lo).y;
        assert!(area > 0.5, "{kind}: UV bounding box {lo}..{hi}");
    }
}

/// A raw OBJ (no mask file beside it) is registered on load; its UVs follow its surface onto the
/// registered mesh. The skin-fit shorts (each vertex on its body vertex's normal, where registration
/// puts it back) without their mask register onto their topology faces (and a ring more), so each
/// registered corner on one of the OBJ's faces must be the OBJ's UV of the same topology vertex on the
/// same face. (The eased fits' vertices slid within the surface when relaxed, so registration, which
/// lays each body vertex along its normal, lands most corners on a neighbouring face: 21 % on the
/// same one.)
#[test]
fn a_raw_objs_uvs_survive_registration() {
    let dir = tempfile::tempdir().unwrap();
    let made = dir.path().join("made");
    ok(drape()
        .args(["--quiet", "garment", "make", "shorts", "--fit", "skin", "--out"])
        .arg(&made));
    let src = made.join("shorts-skin.obj");
    let raw = dir.path().join("raw.obj");
    std::fs::copy(&src, &raw).unwrap();
    let mask = file::read_mask(&src).unwrap();
    let obj = read_obj_mesh(&src).unwrap();
    let ouv = obj.uv.unwrap();
    // Topology face → the OBJ's face on it.
    let obj_face: std::collections::HashMap<u32, usize> =
        mask.topology_faces.iter().enumerate().map(|(f, &t)| (t, f)).collect();
    let assets = BodyAssets::new(default_body().unwrap());
    let lg = assets.garment(&GarmentSpec::Obj(raw.clone())).unwrap();
    let (g, uv) = (&lg.garment, lg.uv.as_ref().unwrap());
    // The reference: a registered corner's UV is the OBJ face on the same topology face, interpolated
    // at the corner's barycentric coordinates in that face's plane (own projection, in f64).
    let reference = |fo: usize, p: glam::Vec3| -> glam::Vec2 {
        let [a, b, c] = obj.faces[fo].map(|v| obj.vertices[v as usize].as_dvec3());
        let (e0, e1, d) = (b - a, c - a, p.as_dvec3() - a);
        let n = e0.cross(e1);
        let w1 = d.cross(e1).dot(n) / n.length_squared();
        let w2 = e0.cross(d).dot(n) / n.length_squared();
        let t = |k: usize| ouv.values[ouv.indices[3 * fo + k] as usize].as_dvec2();
        (t(0) * (1.0 - w1 - w2) + t(1) * w1 + t(2) * w2).as_vec2()
    };
    let (mut matched, mut close, mut worst) = (0usize, 0usize, 0f32);
    let mut errs = Vec::new();
    for (f, tri) in g.faces.iter().enumerate() {
        let Some(&fo) = obj_face.get(&g.topology_faces[f]) else {
            continue;
        };
        for (k, &v) in tri.iter().enumerate() {
            matched += 1;
            let e = (uv.values[uv.indices[3 * f + k] as usize] - reference(fo, g.rest[v as usize])).length();
            close += (e < 1e-4) as usize;
            errs.push(e);
            worst = worst.max(e);
        }
    }
    errs.sort_by(f32::total_cmp);
    let p99 = errs[errs.len() * 99 / 100];
    // Registration grows the mask by a ring of faces; every face of the OBJ is among them.
    assert_eq!(matched, 3 * obj.faces.len(), "registered faces miss some of the OBJ's");
    // The transfer takes the OBJ face the registered face lies on: the same topology face where
    // registration kept the vertices in place (measured: 92 % of corners to 1e-4), a neighbour where it
    // moved them by some mm (the crotch's 2 mm edges), whose UVs differ by the layout's stretch there
    // (measured: 99 % within 0.043, worst 0.08 of the square).
    assert!(
        close * 100 >= matched * 90,
        "only {close} of {matched} corners follow the OBJ's own face"
    );
    assert!(
        p99 < 0.06 && worst < 0.12,
        "registered corners' UVs off the OBJ's by {p99} (p99), {worst} (max)"
    );
}
