//! Shared helpers of the cache integration tests: locating the reference tools (installing them once
//! through scripts/setup-tools.sh when missing: a test that quietly skips is not a test), synthetic
//! animated meshes, and the sidecar the Python validators compare against.
#![allow(dead_code)]

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

use drape_formats::cache::{CacheMeta, MeshDesc, MeshFrame, MeshTopology, UvSet};

pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

static SETUP: Mutex<bool> = Mutex::new(false);

/// Runs scripts/setup-tools.sh once per test binary if `tool` is missing (serialised across threads;
/// the script itself is idempotent, so concurrent test binaries only repeat a cheap check).
fn ensure(tool: &Path) {
    let mut done = SETUP.lock().unwrap_or_else(|e| e.into_inner());
    if !tool.exists() && !*done {
        let st = Command::new("bash")
            .arg(repo_root().join("scripts/setup-tools.sh"))
            .status()
            .expect("run setup-tools.sh");
        assert!(st.success(), "scripts/setup-tools.sh failed");
        *done = true;
    }
    assert!(tool.exists(), "{} missing after scripts/setup-tools.sh", tool.display());
}

/// The virtualenv's python (usd-core importable).
pub fn python() -> PathBuf {
    let p = repo_root().join(".venv/bin/python");
    ensure(&p);
    p
}

/// The Khronos glTF validator package (run through tests/validators/gltf_check.mjs).
pub fn gltf_validator_package() -> PathBuf {
    let p = repo_root().join("node_modules/gltf-validator/package.json");
    ensure(&p);
    p
}

/// Runs a validator script, returns its stdout; panics with the whole report if it fails.
pub fn run_validator(program: &Path, script: &str, args: &[&Path]) -> String {
    let out = Command::new(program)
        .arg(repo_root().join("tests/validators").join(script))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("run {}: {e}", program.display()));
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{script} failed:\n{stdout}\n{stderr}");
    stdout
}

/// A grid garment of `nx × ny` points: quads with one fan of triangles (mixed face sizes), face-varying
/// UVs with a seam along x = 0.
pub fn grid(nx: usize, ny: usize) -> MeshTopology {
    let id = |i: usize, j: usize| (j * nx + i) as u32;
    let (mut counts, mut idx) = (Vec::new(), Vec::new());
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            if (i + j) % 5 == 0 {
                counts.extend([3, 3]);
                idx.extend([
                    id(i, j),
                    id(i + 1, j),
                    id(i + 1, j + 1),
                    id(i, j),
                    id(i + 1, j + 1),
                    id(i, j + 1),
                ]);
            } else {
                counts.push(4);
                idx.extend([id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
    }
    let mut values: Vec<[f32; 2]> = (0..nx * ny)
        .map(|k| [(k % nx) as f32 / nx as f32, (k / nx) as f32 / ny as f32])
        .collect();
    // Seam: the first row of faces sees the points of column 0 with their own UVs (u = 1), the second
    // row with the shared ones, so points (0, 0) and (0, 1) carry two UVs each.
    let seam_base = values.len() as u32;
    values.extend((0..ny).map(|j| [1.0, j as f32 / ny as f32]));
    let first_row_faces = {
        // Faces of row 0: count them by walking the same pattern as above.
        let mut f = 0;
        for i in 0..nx - 1 {
            f += if i % 5 == 0 { 2 } else { 1 };
        }
        f
    };
    let first_row_corners: usize = counts.iter().take(first_row_faces).map(|&c| c as usize).sum();
    let uv_idx: Vec<u32> = idx
        .iter()
        .enumerate()
        .map(|(c, &v)| {
            if c < first_row_corners && (v as usize).is_multiple_of(nx) {
                seam_base + v / nx as u32
            } else {
                v
            }
        })
        .collect();
    MeshTopology {
        num_points: nx * ny,
        face_vertex_counts: counts,
        face_vertex_indices: idx,
        uvs: Some(UvSet::FaceVarying {
            values,
            indices: uv_idx,
        }),
    }
}

/// Deterministic pseudo-random f32 bits in [-2, 2) metres, plus awkward values (-0.0, tiny, huge).
pub fn frame_points(n: usize, frame: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (frame as u64).wrapping_mul(0xD1B5_4A32_D192_ED03);
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 40) as f32 / (1u64 << 24) as f32 * 4.0 - 2.0
    };
    let mut v: Vec<[f32; 3]> = (0..n).map(|_| [next(), next(), next()]).collect();
    if n > 3 {
        v[1] = [-0.0, 1.0e-38, 3.0e7];
        v[2] = [0.1, -1.0e-7, 123.456];
    }
    v
}

pub fn unit_normals(n: usize, frame: usize) -> Vec<[f32; 3]> {
    (0..n)
        .map(|i| {
            let a = (i as f32) * 0.37 + frame as f32 * 0.11;
            [a.cos() * 0.6, 0.8, a.sin() * 0.6]
        })
        .collect()
}

/// Garment (normals, velocities, face-varying UVs) plus a body (points only, vertex UVs).
pub fn two_mesh_meta(start_frame: i64, fps: f64) -> CacheMeta {
    let garment = grid(9, 7);
    let mut body = grid(5, 4);
    body.uvs = Some(UvSet::Vertex(
        (0..body.num_points).map(|k| [k as f32 * 0.05, 0.5]).collect(),
    ));
    CacheMeta {
        root_name: "Drape".into(),
        provenance: vec![],
        fps,
        start_frame,
        meshes: vec![
            MeshDesc {
                name: "garment".into(),
                topology: garment,
                has_normals: true,
                has_velocities: true,
            },
            MeshDesc {
                name: "body".into(),
                topology: body,
                has_normals: false,
                has_velocities: false,
            },
        ],
    }
}

/// Owned data of one frame for every mesh of `meta`.
pub struct FrameData {
    pub points: Vec<Vec<[f32; 3]>>,
    pub normals: Vec<Option<Vec<[f32; 3]>>>,
    pub velocities: Vec<Option<Vec<[f32; 3]>>>,
}

impl FrameData {
    pub fn new(meta: &CacheMeta, frame: usize) -> Self {
        let mut d = FrameData {
            points: vec![],
            normals: vec![],
            velocities: vec![],
        };
        for (k, m) in meta.meshes.iter().enumerate() {
            let n = m.topology.num_points;
            d.points.push(frame_points(n, frame, k as u64 + 1));
            d.normals.push(m.has_normals.then(|| unit_normals(n, frame)));
            d.velocities
                .push(m.has_velocities.then(|| frame_points(n, frame, 100 + k as u64)));
        }
        d
    }

    pub fn frames(&self) -> Vec<MeshFrame<'_>> {
        (0..self.points.len())
            .map(|k| MeshFrame {
                points: &self.points[k],
                normals: self.normals[k].as_deref(),
                velocities: self.velocities[k].as_deref(),
            })
            .collect()
    }
}

fn extent(p: &[[f32; 3]]) -> [[f32; 3]; 2] {
    let mut e = [[f32::INFINITY; 3], [f32::NEG_INFINITY; 3]];
    for q in p {
        for k in 0..3 {
            e[0][k] = e[0][k].min(q[k]);
            e[1][k] = e[1][k].max(q[k]);
        }
    }
    e
}

/// Writes `<dir>/sidecar.json` + `<dir>/samples.bin` for tests/validators/usd_check.py.
pub fn write_usd_sidecar(
    dir: &Path,
    stage: &Path,
    meta: &CacheMeta,
    frames: &[FrameData],
    clips: Option<usize>,
) -> PathBuf {
    let bin = dir.join("samples.bin");
    let mut b = fs::File::create(&bin).unwrap();
    for fd in frames {
        for (k, m) in meta.meshes.iter().enumerate() {
            let mut put = |v: &[[f32; 3]]| {
                for p in v {
                    for x in p {
                        b.write_all(&x.to_le_bytes()).unwrap();
                    }
                }
            };
            put(&fd.points[k]);
            put(&extent(&fd.points[k]));
            if m.has_normals {
                put(fd.normals[k].as_ref().unwrap());
            }
            if m.has_velocities {
                put(fd.velocities[k].as_ref().unwrap());
            }
        }
    }
    let meshes: Vec<serde_json::Value> = meta
        .meshes
        .iter()
        .map(|m| {
            let mut fields = vec!["points", "extent"];
            if m.has_normals {
                fields.push("normals");
            }
            if m.has_velocities {
                fields.push("velocities");
            }
            let uv = match &m.topology.uvs {
                None => serde_json::Value::Null,
                Some(UvSet::Vertex(v)) => serde_json::json!({"interp": "vertex", "values": v}),
                Some(UvSet::FaceVarying { values, indices }) => {
                    serde_json::json!({"interp": "faceVarying", "values": values, "indices": indices})
                }
            };
            serde_json::json!({
                "name": m.name, "num_points": m.topology.num_points, "counts": m.topology.face_vertex_counts,
                "indices": m.topology.face_vertex_indices, "uv": uv, "fields": fields,
            })
        })
        .collect();
    let j = serde_json::json!({
        "stage": stage, "root": meta.root_name, "fps": meta.fps, "start": meta.start_frame,
        "end": meta.start_frame + frames.len() as i64 - 1, "frames": frames.len(), "binary": bin,
        "meshes": meshes, "clips": clips.map(|c| serde_json::json!({"chunks": c})),
    });
    let side = dir.join("sidecar.json");
    fs::write(&side, serde_json::to_string_pretty(&j).unwrap()).unwrap();
    side
}

/// Files under `dir`, recursively, as sorted relative paths.
pub fn list_files(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    fn walk(base: &Path, d: &Path, out: &mut Vec<String>) {
        for e in fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                out.push(format!("{}/", p.strip_prefix(base).unwrap().display()));
                walk(base, &p, out);
            } else {
                out.push(p.strip_prefix(base).unwrap().display().to_string());
            }
        }
    }
    walk(dir, dir, &mut out);
    out.sort();
    out
}
