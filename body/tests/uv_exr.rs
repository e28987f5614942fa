//! The EXR UV images read back bit-identical in an independent reader (OpenEXR from PyPI, in the test
//! virtualenv; `scripts/setup-tools.sh` installs it from tests/requirements.txt).

mod garment_common;

use std::path::{Path, PathBuf};
use std::process::Command;

use drape_body::garment::Topology;
use drape_body::garment::template::{self, GarmentKind, GarmentParams};
use drape_body::uv::{UvAtlas, encode};
use drape_formats::image::{FloatImage, read_exr, write_exr};

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn check(exr: &Path, raw: &Path, h: usize, w: usize) -> std::process::Output {
    Command::new(repo_root().join(".venv/bin/python"))
        .arg(repo_root().join("tests/validators/exr_check.py"))
        .args([exr, raw])
        .args([h.to_string(), w.to_string()])
        .output()
        .expect("run .venv/bin/python (scripts/setup-tools.sh makes it)")
}

#[test]
fn exr_images_read_back_identically_in_openexr() {
    let m = garment_common::body();
    let b = Topology::body(&m);
    let a = UvAtlas::build(&m, &b).unwrap();
    let g = template::make(
        &m,
        &b,
        GarmentKind::LongSleeve,
        &GarmentParams::default_for(GarmentKind::LongSleeve),
        &[],
    )
    .unwrap();
    let mut pose = drape_body::BodyPose::rest(m.num_joints());
    pose.rotations[m.joint("RightArm").unwrap()] = glam::Quat::from_rotation_x(0.7);
    let enc = encode::encode_frame(&m, &b, &a, &g, &[], &pose, None);
    let dir = tempfile::tempdir().unwrap();
    let mut setup_ran = false;
    for (name, img) in &enc.images {
        let mut fi = FloatImage::new(img.height, img.width, 4);
        for i in 0..img.height * img.width {
            fi.data[i * 4..i * 4 + 3].copy_from_slice(&img.data[i * 3..i * 3 + 3]);
            fi.data[i * 4 + 3] = img.mask[i];
        }
        let exr = dir.path().join(format!("{name}.exr"));
        write_exr(&exr, &fi).unwrap();
        // Our own reader agrees bit for bit.
        let back = read_exr(&exr).unwrap();
        assert!(
            back.data.iter().zip(&fi.data).all(|(a, b)| a.to_bits() == b.to_bits()),
            "{name}"
        );
        let raw = dir.path().join(format!("{name}.f32"));
        std::fs::write(&raw, fi.data.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>()).unwrap();
        let mut out = check(&exr, &raw, img.height, img.width);
        if !out.status.success() && !setup_ran && String::from_utf8_lossy(&out.stderr).contains("ModuleNotFoundError") {
            setup_ran = true;
            let st = Command::new("bash")
                .arg(repo_root().join("scripts/setup-tools.sh"))
                .status()
                .unwrap();
            assert!(st.success(), "scripts/setup-tools.sh failed");
            out = check(&exr, &raw, img.height, img.width);
        }
        let (so, se) = (
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr),
        );
        assert!(out.status.success(), "{name}: {so}\n{se}");
        assert!(so.contains("bit-identical"), "{so}");
    }
    // The validator itself fails on a changed value (so the check above can fail).
    let (name, img) = &enc.images[0];
    let mut fi = FloatImage::new(img.height, img.width, 4);
    fi.data.iter_mut().enumerate().for_each(|(i, v)| *v = i as f32);
    let exr = dir.path().join("bad.exr");
    write_exr(&exr, &fi).unwrap();
    fi.data[1234] += 0.5;
    let raw = dir.path().join("bad.f32");
    std::fs::write(&raw, fi.data.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>()).unwrap();
    let out = check(&exr, &raw, img.height, img.width);
    assert!(!out.status.success(), "{name}: the validator missed a changed pixel");
}
