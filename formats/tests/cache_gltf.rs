//! GLB caches checked with the Khronos glTF validator (tests/validators/gltf_check.cjs) and an
//! independent numpy read-back (tests/validators/gltf_readback.py) of morph targets, sparse accessors,
//! STEP weights, UV splitting and the skeleton animation.

mod cache_common;

use std::fs;
use std::io::Write;
use std::path::Path;
use std::process::Command;

use cache_common::*;
use drape_formats::cache::{
    AnimatedMeshWriter, CacheMeta, GltfCacheDesc, GltfCacheWriter, MeshDesc, MeshFrame, Skeleton, SkinnedMeshDesc, Trs,
};

/// Warnings we accept from the validator: none so far (the list is passed to gltf_check.cjs).
const ACCEPTED_WARNINGS: &[&str] = &[];

fn garment_meta() -> CacheMeta {
    CacheMeta {
        root_name: "Drape".into(),
        provenance: vec![],
        fps: 30.0,
        start_frame: 0,
        meshes: vec![MeshDesc {
            name: "garment".into(),
            topology: grid(9, 7),
            has_normals: true,
            has_velocities: false,
        }],
    }
}

/// Frame f moves only the first 3f points (sparse early, dense late); frame 0 is the rest shape.
fn garment_frame(n: usize, f: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let base = frame_points(n, 0, 7);
    let moved = frame_points(n, f, 8);
    let pts = (0..n).map(|i| if i < 3 * f { moved[i] } else { base[i] }).collect();
    (pts, unit_normals(n, f.min(1)))
}

fn quat_y(a: f32) -> [f32; 4] {
    [0.0, (a / 2.0).sin(), 0.0, (a / 2.0).cos()]
}

/// A 3-joint chain (hips -> spine -> head) skinning a small grid.
fn body() -> SkinnedMeshDesc {
    let topology = grid(5, 4);
    let n = topology.num_points;
    let rest = vec![
        Trs {
            translation: [0.0, 1.0, 0.0],
            ..Trs::IDENTITY
        },
        Trs {
            translation: [0.0, 0.3, 0.0],
            ..Trs::IDENTITY
        },
        Trs {
            translation: [0.0, 0.4, 0.0],
            ..Trs::IDENTITY
        },
    ];
    // Rest globals are pure translations at heights 1.0, 1.3, 1.7: inverse binds translate back down.
    let ibm = |y: f32| {
        [
            1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -y, 0.0, 1.0,
        ]
    };
    SkinnedMeshDesc {
        name: "body".into(),
        bind_points: (0..n)
            .map(|i| [(i % 5) as f32 * 0.1, 1.0 + (i / 5) as f32 * 0.2, 0.0])
            .collect(),
        bind_normals: Some(vec![[0.0, 0.0, 1.0]; n]),
        joints: (0..n)
            .map(|i| [(i / 5).min(2) as u16, ((i / 5) + 1).min(2) as u16, 1, 2])
            .collect(),
        weights: (0..n)
            .map(|i| {
                if i / 5 >= 2 {
                    [1.0, 0.0, 0.0, 0.0]
                } else {
                    [0.75, 0.25, 0.0, 0.0]
                }
            })
            .collect(),
        skeleton: Skeleton {
            joint_names: vec!["hips".into(), "spine".into(), "head".into()],
            parents: vec![None, Some(0), Some(1)],
            inverse_bind: vec![ibm(1.0), ibm(1.3), ibm(1.7)],
            rest,
        },
        topology,
    }
}

fn pose(f: usize) -> Vec<Trs> {
    (0..3)
        .map(|j| Trs {
            translation: [0.01 * f as f32, [1.0, 0.3, 0.4][j], 0.0],
            rotation: quat_y(0.1 * f as f32 * (j + 1) as f32),
            scale: [1.0, 1.0 + 0.01 * j as f32, 1.0],
        })
        .collect()
}

#[test]
fn glb_validates_and_reads_back() {
    let out = tempfile::tempdir().unwrap();
    let side = tempfile::tempdir().unwrap();
    let glb = out.path().join("preview.glb");
    let meta = garment_meta();
    let n = meta.meshes[0].topology.num_points;
    let desc = GltfCacheDesc {
        meta: meta.clone(),
        skinned: Some(body()),
    };
    let mut w = GltfCacheWriter::create(&glb, &desc).unwrap();
    let n_frames = 20;
    let mut pts_bin = fs::File::create(side.path().join("points.bin")).unwrap();
    let mut pose_bin = fs::File::create(side.path().join("poses.bin")).unwrap();
    for f in 0..n_frames {
        let (p, nm) = garment_frame(n, f);
        let ps = pose(f);
        w.write_posed_frame(
            &[MeshFrame {
                points: &p,
                normals: Some(&nm),
                velocities: None,
            }],
            Some(&ps),
        )
        .unwrap();
        for x in p.iter().flatten() {
            pts_bin.write_all(&x.to_le_bytes()).unwrap();
        }
        for t in &ps {
            for x in t.translation.iter().chain(&t.rotation).chain(&t.scale) {
                pose_bin.write_all(&x.to_le_bytes()).unwrap();
            }
        }
    }
    let source = w.vertex_source(0).to_vec();
    assert!(source.len() > n, "the UV seam must split points");
    let files = Box::new(w).finish().unwrap();
    assert_eq!(files, vec![glb.clone()]);
    assert_eq!(
        list_files(out.path()),
        vec!["preview.glb".to_string()],
        "temporaries left behind"
    );

    gltf_validator_package();
    let mut args: Vec<&Path> = vec![&glb];
    let accepted: Vec<std::path::PathBuf> = ACCEPTED_WARNINGS.iter().map(|s| s.into()).collect();
    args.extend(accepted.iter().map(|p| p.as_path()));
    let report = run_validator(Path::new("node"), "gltf_check.cjs", &args);
    println!("{report}");
    assert!(report.contains("\"numErrors\": 0"), "{report}");

    let t = &meta.meshes[0].topology;
    let uv = match &t.uvs {
        Some(drape_formats::cache::UvSet::FaceVarying { values, indices }) => {
            serde_json::json!({"values": values, "indices": indices})
        }
        _ => unreachable!(),
    };
    let b = body();
    let j = serde_json::json!({
        "glb": glb, "fps": 30.0, "frames": n_frames, "binary": side.path().join("points.bin"),
        "morph": [{"name": "garment", "num_points": n, "vertex_source": source, "counts": t.face_vertex_counts,
                   "indices": t.face_vertex_indices, "uv": uv}],
        "skin": {"inverse_bind": b.skeleton.inverse_bind, "parents": b.skeleton.parents,
                 "binary": side.path().join("poses.bin")},
    });
    let sc = side.path().join("sidecar.json");
    fs::write(&sc, j.to_string()).unwrap();
    let rb = run_validator(&python(), "gltf_readback.py", &[&sc]);
    println!("{rb}");
    // The file really uses sparse accessors for the early, mostly-still frames.
    let bytes = fs::read(&glb).unwrap();
    let jl = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let doc: serde_json::Value = serde_json::from_slice(&bytes[20..20 + jl]).unwrap();
    let sparse = doc["accessors"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|a| a.get("sparse").is_some())
        .count();
    assert!(sparse >= 5, "expected sparse targets and weights, got {sparse}");
}

#[test]
fn morph_only_glb_through_the_generic_trait() {
    let out = tempfile::tempdir().unwrap();
    let glb = out.path().join("g.glb");
    let meta = garment_meta();
    let n = meta.meshes[0].topology.num_points;
    let mut w: Box<dyn AnimatedMeshWriter> =
        Box::new(GltfCacheWriter::create(&glb, &GltfCacheDesc { meta, skinned: None }).unwrap());
    for f in 0..3 {
        let (p, nm) = garment_frame(n, f * 10);
        w.write_frame(&[MeshFrame {
            points: &p,
            normals: Some(&nm),
            velocities: None,
        }])
        .unwrap();
    }
    w.finish().unwrap();
    gltf_validator_package();
    let report = run_validator(Path::new("node"), "gltf_check.cjs", &[&glb]);
    assert!(report.contains("\"ok\": true"), "{report}");
}

#[test]
fn bad_frames_leave_no_file() {
    let out = tempfile::tempdir().unwrap();
    let glb = out.path().join("bad.glb");
    let meta = garment_meta();
    let n = meta.meshes[0].topology.num_points;
    let desc = GltfCacheDesc {
        meta,
        skinned: Some(body()),
    };
    let mut w = GltfCacheWriter::create(&glb, &desc).unwrap();
    let (p, nm) = garment_frame(n, 1);
    w.write_posed_frame(
        &[MeshFrame {
            points: &p,
            normals: Some(&nm),
            velocities: None,
        }],
        Some(&pose(0)),
    )
    .unwrap();
    let mut bad = p.clone();
    bad[4][0] = f32::INFINITY;
    let e = w.write_posed_frame(
        &[MeshFrame {
            points: &bad,
            normals: Some(&nm),
            velocities: None,
        }],
        Some(&pose(1)),
    );
    let e = e.unwrap_err().to_string();
    assert!(
        e.contains("bad.glb") && e.contains("frame 1") && e.contains("'points'"),
        "{e}"
    );
    let mut ps = pose(1);
    ps[2].rotation = [0.0, 0.0, 0.0, 2.0];
    let e = w.write_posed_frame(
        &[MeshFrame {
            points: &p,
            normals: Some(&nm),
            velocities: None,
        }],
        Some(&ps),
    );
    assert!(e.unwrap_err().to_string().contains("head"));
    let e = w.write_posed_frame(
        &[MeshFrame {
            points: &p,
            normals: Some(&nm),
            velocities: None,
        }],
        None,
    );
    assert!(e.unwrap_err().to_string().contains("pose"));
    Box::new(w).abort();
    assert_eq!(list_files(out.path()), Vec::<String>::new());
}

#[test]
fn inconsistent_skin_is_rejected_at_create() {
    let out = tempfile::tempdir().unwrap();
    let mut b = body();
    b.weights[3] = [0.5, 0.2, 0.0, 0.0];
    let desc = GltfCacheDesc {
        meta: garment_meta(),
        skinned: Some(b),
    };
    let e = GltfCacheWriter::create(&out.path().join("x.glb"), &desc)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("point 3") && e.contains("weights"), "{e}");
    let mut b = body();
    b.skeleton.parents[0] = Some(2);
    let desc = GltfCacheDesc {
        meta: garment_meta(),
        skinned: Some(b),
    };
    assert!(GltfCacheWriter::create(&out.path().join("x.glb"), &desc).is_err());
    assert_eq!(list_files(out.path()), Vec::<String>::new());
    let _ = Command::new("true").status();
}

/// The validator run must be able to fail: a GLB whose POSITION data no longer matches its declared
/// bounds is reported as an error.
#[test]
fn gltf_check_detects_a_corrupted_buffer() {
    let out = tempfile::tempdir().unwrap();
    let glb = out.path().join("c.glb");
    let meta = garment_meta();
    let n = meta.meshes[0].topology.num_points;
    let mut w = GltfCacheWriter::create(&glb, &GltfCacheDesc { meta, skinned: None }).unwrap();
    let (p, nm) = garment_frame(n, 0);
    w.write_posed_frame(
        &[MeshFrame {
            points: &p,
            normals: Some(&nm),
            velocities: None,
        }],
        None,
    )
    .unwrap();
    Box::new(w).finish().unwrap();
    let mut bytes = fs::read(&glb).unwrap();
    let jl = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let doc: serde_json::Value = serde_json::from_slice(&bytes[20..20 + jl]).unwrap();
    let acc = &doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
        .as_u64()
        .unwrap() as usize];
    let view = &doc["bufferViews"][acc["bufferView"].as_u64().unwrap() as usize];
    let at = 28 + jl + view["byteOffset"].as_u64().unwrap() as usize;
    bytes[at..at + 4].copy_from_slice(&1000.0f32.to_le_bytes());
    fs::write(&glb, bytes).unwrap();
    gltf_validator_package();
    let o = Command::new("node")
        .arg(repo_root().join("tests/validators/gltf_check.cjs"))
        .arg(&glb)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&o.stdout);
    assert!(
        !o.status.success() && report.contains("ACCESSOR_MAX_MISMATCH"),
        "{report}"
    );
}
