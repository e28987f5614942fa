//! `drape garment fit` and `drape run` on garments made elsewhere, end to end: units refused at once,
//! broken meshes named, never a panic or a partial output, a GLB from a game engine fitted and draped.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use common::{drape, motion, ok};

/// Write an OBJ of `v` (file units) and triangles `f`.
fn obj(path: &Path, v: &[[f32; 3]], f: &[[u32; 3]]) {
    let mut s = String::new();
    for p in v {
        s += &format!("v {} {} {}\n", p[0], p[1], p[2]);
    }
    for t in f {
        s += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    std::fs::write(path, s).unwrap();
}

/// An open tube (a sleeve, a skirt) of `r` and height `h`, 16 segments by 8 rings, around `c`.
fn tube(c: [f32; 3], r: f32, h: f32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let (n, m) = (16u32, 8u32);
    let mut v = vec![];
    for j in 0..m {
        for i in 0..n {
            let a = std::f32::consts::TAU * i as f32 / n as f32;
            v.push([
                c[0] + r * a.sin(),
                c[1] + h * j as f32 / (m - 1) as f32,
                c[2] + r * a.cos(),
            ]);
        }
    }
    let mut f = vec![];
    for j in 0..m - 1 {
        for i in 0..n {
            let (a, b) = (j * n + i, j * n + (i + 1) % n);
            f.push([a, b, b + n]);
            f.push([a, b + n, a + n]);
        }
    }
    (v, f)
}

fn refused(args: &[&str], dir: &Path) -> (String, Duration) {
    let t = Instant::now();
    let out = drape().args(args).current_dir(dir).output().unwrap();
    let took = t.elapsed();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{args:?}: exit {:?}: {stderr}", out.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
    (stderr, took)
}

#[test]
fn a_mesh_no_unit_makes_a_garment_is_refused_in_under_a_second() {
    let dir = tempfile::tempdir().unwrap();
    // 6 units tall: 6 m, 6 cm or 6 mm; none is a garment.
    let (v, f) = tube([0.0, 0.0, 0.0], 1.2, 6.0);
    obj(&dir.path().join("odd.obj"), &v, &f);
    let (e, took) = refused(&["garment", "fit", "odd.obj", "--out", "fitted.obj"], dir.path());
    assert!(
        e.contains("odd.obj: units:") && e.contains("no unit makes that a garment"),
        "{e}"
    );
    // The check is milliseconds (bounding box); the second is the issue's bound, with the process
    // start and a loaded machine inside it.
    assert!(took < Duration::from_secs(1), "refused after {took:?}");
    assert!(!dir.path().join("fitted.obj").exists() && !dir.path().join("fitted.fit.json").exists());
    // Units given that make it absurd: named, with what would fit.
    let (v, f) = tube([0.0, 80.0, 0.0], 15.0, 60.0);
    obj(&dir.path().join("cm.obj"), &v, &f);
    let (e, _) = refused(
        &["garment", "fit", "cm.obj", "--units", "m", "--out", "fitted.obj"],
        dir.path(),
    );
    assert!(e.contains("--units m") && e.contains("give --units cm"), "{e}");
}

#[test]
fn avatar_heights_that_cannot_be_are_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let (v, f) = tube([0.0, 80.0, 0.0], 15.0, 60.0);
    obj(&dir.path().join("cm.obj"), &v, &f);
    let fit = |h: &str| {
        let t = Instant::now();
        let out = drape()
            .args(["garment", "fit", "cm.obj", "--out", "fitted.obj", "--avatar-height", h])
            .current_dir(dir.path())
            .output()
            .unwrap();
        (out, t.elapsed())
    };
    // A bare 186 is not 186 m: the unit is asked for (a usage error, before anything is read).
    let (out, _) = fit("186");
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(e.contains("give its unit (e.g. 186cm)"), "{e}");
    // A child's avatar: a scale no fit accepts, named with both heights, in milliseconds.
    let (e, took) = refused(
        &[
            "garment",
            "fit",
            "cm.obj",
            "--out",
            "fitted.obj",
            "--avatar-height",
            "110cm",
        ],
        dir.path(),
    );
    assert!(
        e.contains("an avatar 1.100 m tall would scale the garment by") && e.contains("only 0.80-1.25"),
        "{e}"
    );
    assert!(took < Duration::from_secs(2), "refused after {took:?}");
    // The size given and the size fitted exclude each other.
    let out = drape()
        .args([
            "garment",
            "fit",
            "cm.obj",
            "--out",
            "f.obj",
            "--avatar-height",
            "1.9",
            "--allow-scale",
        ])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(e.contains("cannot be used with"), "{e}");
    assert!(!dir.path().join("fitted.obj").exists() && !dir.path().join("fitted.fit.json").exists());
}

#[test]
fn drape_run_on_an_unfitted_mesh_points_at_garment_fit_at_once() {
    let dir = tempfile::tempdir().unwrap();
    // A skirt-sized tube in centimetres, where the body's hips are.
    let (v, f) = tube([0.0, 55.0, 2.0], 18.0, 45.0);
    obj(&dir.path().join("skirt-cm.obj"), &v, &f);
    let walk = motion("walk");
    let (e, took) = refused(
        &[
            "run",
            "--motion",
            walk.to_str().unwrap(),
            "--garment",
            "skirt-cm.obj",
            "--baseline",
            "--out",
            "o.pc2",
        ],
        dir.path(),
    );
    assert!(
        e.contains("not a garment in metres") && e.contains("in cm it would be"),
        "{e}"
    );
    assert!(
        e.contains("drape garment fit skirt-cm.obj") && e.contains("--fit-garment"),
        "{e}"
    );
    assert!(took < Duration::from_secs(2), "refused after {took:?}");
    // In metres but off the body (a scene's origin elsewhere): said too.
    let (v, f) = tube([3.0, 0.55, 2.0], 0.18, 0.45);
    obj(&dir.path().join("away.obj"), &v, &f);
    let (e, _) = refused(
        &[
            "run",
            "--motion",
            walk.to_str().unwrap(),
            "--garment",
            "away.obj",
            "--baseline",
            "--out",
            "o.pc2",
        ],
        dir.path(),
    );
    assert!(
        e.contains("not on the default body's rest pose") && e.contains("drape garment fit"),
        "{e}"
    );
    assert!(!dir.path().join("o.pc2").exists());
}

#[test]
fn broken_meshes_get_a_named_error_or_a_repair_never_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let (mut v, mut f) = tube([0.0, 0.6, 0.02], 0.17, 0.4);
    // A flap on an inner edge of the tube (the diagonal of its first quad): three triangles on it.
    v.push([0.0, 0.7, 0.4]);
    f.push([f[0][0], f[0][2], v.len() as u32 - 1]);
    obj(&dir.path().join("flap.obj"), &v, &f);
    let (e, _) = refused(&["garment", "fit", "flap.obj", "--out", "fitted.obj"], dir.path());
    assert!(
        e.contains("flap.obj: the mesh is non-manifold") && e.contains("shared by 3 triangles"),
        "{e}"
    );
    // Two sleeves never sewn to anything: two equal pieces.
    let (v1, f1) = tube([0.3, 1.1, 0.0], 0.06, 0.3);
    let (v2, f2) = tube([-0.3, 1.1, 0.0], 0.06, 0.3);
    let n = v1.len() as u32;
    let v: Vec<_> = v1.into_iter().chain(v2).collect();
    let f: Vec<_> = f1.into_iter().chain(f2.into_iter().map(|t| t.map(|i| i + n))).collect();
    obj(&dir.path().join("apart.obj"), &v, &f);
    let (e, _) = refused(&["garment", "fit", "apart.obj", "--out", "fitted.obj"], dir.path());
    assert!(e.contains("apart.obj: the mesh is 2 separate pieces"), "{e}");
    assert!(!dir.path().join("fitted.obj").exists());
}

/// A GLB by hand (the spec's layout): one mesh, positions as given, no node transform.
fn glb(path: &Path, v: &[[f32; 3]], f: &[[u32; 3]]) {
    let mut bin: Vec<u8> = v.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
    let pos_len = bin.len();
    bin.extend(f.iter().flatten().flat_map(|i| i.to_le_bytes()));
    let (lo, hi) = v.iter().fold(([f32::MAX; 3], [f32::MIN; 3]), |(mut l, mut h), p| {
        for k in 0..3 {
            l[k] = l[k].min(p[k]);
            h[k] = h[k].max(p[k]);
        }
        (l, h)
    });
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],
        "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],
        "buffers":[{{"byteLength":{}}}],
        "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":{pos_len}}},{{"buffer":0,"byteOffset":{pos_len},"byteLength":{}}}],
        "accessors":[{{"bufferView":0,"componentType":5126,"count":{},"type":"VEC3","min":{lo:?},"max":{hi:?}}},
                     {{"bufferView":1,"componentType":5125,"count":{},"type":"SCALAR"}}]}}"#,
        bin.len(),
        bin.len() - pos_len,
        v.len(),
        3 * f.len()
    );
    let mut json = json.into_bytes();
    while json.len() % 4 != 0 {
        json.push(b' ');
    }
    let mut out = Vec::new();
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend(((12 + 8 + json.len() + 8 + bin.len()) as u32).to_le_bytes());
    out.extend((json.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(json);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    std::fs::write(path, out).unwrap();
}

#[test]
fn a_game_asset_glb_in_centimetres_facing_x_is_fitted_and_drapes() {
    let dir = tempfile::tempdir().unwrap();
    ok(drape()
        .args(["garment", "make", "trousers", "--quiet", "--out"])
        .arg(dir.path()));
    let (v, f) = drape_stages::body::garment::mesh::read_obj(&dir.path().join("trousers.obj")).unwrap();
    // Turned to face +X (a quarter turn about Y), in centimetres, 2 m to the side.
    let moved: Vec<[f32; 3]> = v
        .iter()
        .map(|p| [100.0 * p.z + 200.0, 100.0 * p.y, -100.0 * p.x])
        .collect();
    glb(&dir.path().join("asset.glb"), &moved, &f);
    let out = ok(drape()
        .args(["garment", "fit", "asset.glb", "--out", "fitted.obj"])
        .current_dir(dir.path()));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("units cm (detected), up Y (detected), front was +X"),
        "{stdout}"
    );
    for f in ["fitted.obj", "fitted.garment.json", "fitted.fit.json", "fitted.fit.png"] {
        assert!(dir.path().join(f).is_file(), "{f} missing: {stdout}");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("fitted.fit.json")).unwrap()).unwrap();
    assert!(report["registration_mean_mm"].as_f64().unwrap() < 5.0, "{report}");
    // And it drapes as any registered garment.
    let walk = motion("walk");
    ok(drape()
        .args([
            "run",
            "--quiet",
            "--baseline",
            "--frames",
            "0..3",
            "--garment",
            "fitted.obj",
            "--out",
            "d.pc2",
        ])
        .arg("--motion")
        .arg(&walk)
        .current_dir(dir.path()));
    assert!(dir.path().join("d.pc2").is_file());
}
