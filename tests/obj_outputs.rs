//! `.obj` is one output kind for every command that writes frames (issue 16 §1: one `OutputKind`):
//! `drape run`, `drape simulate` and `drape body pose` each write the folder `NAME/` of
//! `NAME.NNNN.obj` (motion frame numbers), read here by the body crate's OBJ parser (not the writer's
//! code) and compared with the PC2 of the same frames, read from its published layout.

mod common;

use std::path::Path;

use common::{drape, motion, ok, read_pc2, tree};
use drape_stages::body::garment::mesh::read_obj_mesh;

/// The frames of an OBJ folder, in file order: (vertices, whether every face corner has a UV, faces).
type ObjFrame = (Vec<[f32; 3]>, bool, Vec<[u32; 3]>);

fn obj_frames(dir: &Path, stem: &str, frames: std::ops::Range<usize>) -> Vec<ObjFrame> {
    let names: Vec<String> = tree(dir).iter().map(|p| p.display().to_string()).collect();
    let want: Vec<String> = frames.clone().map(|f| format!("{stem}.{f:04}.obj")).collect();
    assert_eq!(names, want, "{}", dir.display());
    want.iter()
        .map(|n| {
            let m = read_obj_mesh(&dir.join(n)).unwrap();
            (
                m.vertices.iter().map(|v| v.to_array()).collect(),
                m.uv.is_some(),
                m.faces,
            )
        })
        .collect()
}

fn max_diff(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .flat_map(|(p, q)| (0..3).map(move |k| (p[k] - q[k]).abs()))
        .fold(0.0, f32::max)
}

#[test]
fn run_simulate_and_body_pose_write_obj_folders_equal_to_their_pc2() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // drape run: the garment then the body in each file, the same points as the PC2 pair.
    ok(drape()
        .args([
            "run",
            "--quiet",
            "--baseline",
            "--garment",
            "shorts",
            "--with-body",
            "--frames",
            "2..5",
        ])
        .arg("--motion")
        .arg(motion("walk"))
        .arg("--out")
        .arg(d.join("walk.OBJ"))
        .arg("--out")
        .arg(d.join("walk.pc2")));
    let garment = read_pc2(&d.join("walk.pc2"));
    let body = read_pc2(&d.join("walk.body.pc2"));
    let frames = obj_frames(&d.join("walk"), "walk", 2..5);
    let body_faces = drape_stages::body::default_body::default_body().unwrap().faces.len();
    for (i, (v, uv, faces)) in frames.iter().enumerate() {
        let n = garment[i].len();
        assert_eq!(v.len(), n + body[i].len(), "frame {i}: garment and body points");
        assert_eq!(max_diff(&v[..n], &garment[i]), 0.0, "frame {i}: garment");
        assert_eq!(max_diff(&v[n..], &body[i]), 0.0, "frame {i}: body");
        assert!(*uv, "frame {i}: every corner has a UV");
        // The body's faces index past the garment's points (OBJ indices are global over the file).
        let on_body = faces.iter().filter(|f| f.iter().all(|&k| k as usize >= n)).count();
        let on_garment = faces.iter().filter(|f| f.iter().all(|&k| (k as usize) < n)).count();
        assert_eq!(on_body, body_faces, "frame {i}: body faces");
        assert_eq!(on_garment + on_body, faces.len(), "frame {i}: a face spans both meshes");
    }
    // drape simulate (deterministic: the same run writes the same points in either format).
    for out in ["sim.obj", "sim.pc2"] {
        ok(drape()
            .args(["simulate", "--quiet", "--garment", "shorts", "--frames", "0..3"])
            .arg("--motion")
            .arg(motion("walk"))
            .arg("--out")
            .arg(d.join(out)));
    }
    let sim = read_pc2(&d.join("sim.pc2"));
    for (i, (v, _, _)) in obj_frames(&d.join("sim"), "sim", 0..3).iter().enumerate() {
        assert_eq!(max_diff(v, &sim[i]), 0.0, "simulate frame {i}");
    }
    // drape body pose.
    for out in ["kick.obj", "kick.pc2"] {
        ok(drape()
            .args(["body", "pose", "--quiet", "--frames", "3..6"])
            .arg("--motion")
            .arg(motion("kick"))
            .arg("--out")
            .arg(d.join(out)));
    }
    let posed = read_pc2(&d.join("kick.pc2"));
    for (i, (v, uv, _)) in obj_frames(&d.join("kick"), "kick", 3..6).iter().enumerate() {
        assert_eq!(max_diff(v, &posed[i]), 0.0, "body pose frame {i}");
        assert!(*uv, "the body's atlas UVs");
    }
}
