//! PC2 against an independent numpy/struct reading of the published layout, and .pc16 written by numpy
//! (float16) read back by drape.

mod cache_common;

use std::fs;
use std::io::Write;
use std::process::Command;

use cache_common::*;
use drape_formats::cache::{CacheMeta, MeshDesc, MeshFrame, create_writer, read_pc2, read_pc16};

fn meta() -> CacheMeta {
    CacheMeta {
        root_name: "Drape".into(),
        provenance: vec![],
        fps: 25.0,
        start_frame: 12,
        meshes: vec![MeshDesc {
            name: "garment".into(),
            topology: grid(6, 5),
            has_normals: false,
            has_velocities: false,
        }],
    }
}

#[test]
fn pc2_matches_the_published_layout_and_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cloth.pc2");
    let expected = dir.path().join("expected.bin");
    let m = meta();
    let n = m.meshes[0].topology.num_points;
    let mut w = create_writer(&path, &m, None).unwrap();
    let mut e = fs::File::create(&expected).unwrap();
    let frames: Vec<Vec<[f32; 3]>> = (0..9).map(|f| frame_points(n, f, 3)).collect();
    for p in &frames {
        w.write_frame(&[MeshFrame::points(p)]).unwrap();
        for x in p.iter().flatten() {
            e.write_all(&x.to_le_bytes()).unwrap();
        }
    }
    w.finish().unwrap();
    drop(e);
    let o = Command::new(python())
        .arg(repo_root().join("tests/validators/pc2_check.py"))
        .args(["read".as_ref(), path.as_os_str(), expected.as_os_str()])
        .args([n.to_string(), "9".into(), "12".into()])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let c = read_pc2(&path).unwrap();
    assert_eq!((c.start_frame, c.sample_rate, c.num_points), (12.0, 1.0, n));
    assert_eq!(c.frames, frames);
}

#[test]
fn pc16_from_numpy_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cloth.pc16");
    let (n, frames) = (40usize, 5usize);
    let st = Command::new(python())
        .arg(repo_root().join("tests/validators/pc2_check.py"))
        .args(["write16".as_ref(), path.as_os_str()])
        .args([n.to_string(), frames.to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let c = read_pc16(&path).unwrap();
    assert_eq!(
        (c.start_frame, c.sample_rate, c.num_points, c.frames.len()),
        (3.0, 1.0, n, frames)
    );
    for (f, fr) in c.frames.iter().enumerate() {
        for (p, v) in fr.iter().enumerate() {
            for (k, &value) in v.iter().enumerate() {
                let i = p * 3 + k;
                assert_eq!(
                    value,
                    ((i % 17) as f32 - 8.0) / 8.0 + f as f32 / 16.0,
                    "frame {f} point {p}"
                );
            }
        }
    }
    // The float32 reader refuses the float16 file (its length does not match the header).
    assert!(read_pc2(&path).is_err());
}
