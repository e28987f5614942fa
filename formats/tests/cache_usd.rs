//! USD caches checked against Pixar's usd-core (tests/validators/usd_check.py): every sample bit-exact,
//! topology, UVs, stage metadata, extents, value clips across chunk boundaries, UsdValidation clean.

mod cache_common;

use std::fs;
use std::path::Path;
use std::process::Command;

use cache_common::*;
use drape_formats::cache::{
    AnimatedMeshWriter, CacheError, CacheMeta, MeshDesc, MeshFrame, UsdCacheOptions, UsdCacheWriter, UsdEncoding,
};

fn write_cache(path: &Path, meta: &CacheMeta, frames: &[FrameData], opts: UsdCacheOptions) -> Vec<std::path::PathBuf> {
    let mut w: Box<dyn AnimatedMeshWriter> = Box::new(UsdCacheWriter::create(path, meta, opts).unwrap());
    for f in frames {
        w.write_frame(&f.frames()).unwrap();
    }
    w.finish().unwrap()
}

fn check_with_usd_core(encoding: UsdEncoding, clip_frames: Option<usize>, n_frames: usize) {
    check_with_usd_core_at(encoding, clip_frames, n_frames, 24.0);
}

fn check_with_usd_core_at(encoding: UsdEncoding, clip_frames: Option<usize>, n_frames: usize, fps: f64) {
    let out = tempfile::tempdir().unwrap();
    let side_dir = tempfile::tempdir().unwrap();
    let ext = if encoding == UsdEncoding::Usda { "usda" } else { "usdc" };
    let stage = out.path().join(format!("cache.{ext}"));
    let meta = two_mesh_meta(3, fps);
    let frames: Vec<FrameData> = (0..n_frames).map(|f| FrameData::new(&meta, f)).collect();
    let files = write_cache(&stage, &meta, &frames, UsdCacheOptions { encoding, clip_frames });
    let chunks = clip_frames.map(|c| n_frames.div_ceil(c));
    assert_eq!(files.len(), 1 + chunks.map_or(0, |c| c + 1));
    // Nothing but the final files: no temporaries or spools left behind.
    let mut want: Vec<String> = files
        .iter()
        .map(|f| f.strip_prefix(out.path()).unwrap().display().to_string())
        .collect();
    if clip_frames.is_some() {
        want.push("cache.clips/".into());
    }
    want.sort();
    assert_eq!(list_files(out.path()), want);
    let side = write_usd_sidecar(side_dir.path(), &stage, &meta, &frames, chunks);
    let report = run_validator(&python(), "usd_check.py", &[&side]);
    assert!(report.contains("\"ok\": true"), "{report}");
    println!("{report}");
    if let Ok(keep) = std::env::var("DRAPE_KEEP_CACHE") {
        let _ = Command::new("cp")
            .arg("-r")
            .arg(out.path())
            .arg(side_dir.path())
            .arg(keep)
            .status();
    }
    // Every chunk is a valid stage on its own too (metadata + its own frames).
    if let Some(c) = clip_frames {
        let c = c.min(n_frames);
        let chunk = &files[2];
        let script = "import sys\nfrom pxr import Usd\ns = Usd.Stage.Open(sys.argv[1])\nprint(s.GetStartTimeCode(), s.GetEndTimeCode(), len(s.GetPrimAtPath('/Drape/garment').GetAttribute('points').GetTimeSamples()))";
        let o = Command::new(python()).args(["-c", script]).arg(chunk).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(
            String::from_utf8_lossy(&o.stdout).trim(),
            format!("3.0 {}.0 {c}", 3 + c - 1)
        );
    }
}

#[test]
fn usdc_single_layer_reads_back_bit_exact() {
    check_with_usd_core(UsdEncoding::Usdc, None, 12);
}

#[test]
fn usda_single_layer_reads_back_bit_exact() {
    check_with_usd_core(UsdEncoding::Usda, None, 12);
}

#[test]
fn usdc_value_clips_read_across_chunk_boundaries() {
    check_with_usd_core(UsdEncoding::Usdc, Some(5), 13);
}

#[test]
fn usda_value_clips_read_across_chunk_boundaries() {
    check_with_usd_core(UsdEncoding::Usda, Some(4), 9);
}

/// 29.97 fps is not a float: the crate writer stores it as a full double instead of inlining it.
#[test]
fn ntsc_rate_round_trips() {
    check_with_usd_core_at(UsdEncoding::Usdc, Some(4), 6, 29.97);
    check_with_usd_core_at(UsdEncoding::Usda, None, 2, 29.97);
}

#[test]
fn one_frame_clip_cache() {
    check_with_usd_core(UsdEncoding::Usdc, Some(3), 1);
}

/// Writes 3 good frames, then `bad`; the error must name file, frame and field; abort leaves nothing.
fn bad_frame_leaves_nothing(opts: UsdCacheOptions, bad: impl Fn(&mut FrameData), expect: &[&str]) {
    let out = tempfile::tempdir().unwrap();
    let stage = out.path().join("cache.usdc");
    let meta = two_mesh_meta(0, 30.0);
    let mut w: Box<dyn AnimatedMeshWriter> = Box::new(UsdCacheWriter::create(&stage, &meta, opts).unwrap());
    for f in 0..3 {
        w.write_frame(&FrameData::new(&meta, f).frames()).unwrap();
    }
    let mut f = FrameData::new(&meta, 3);
    bad(&mut f);
    let e = w.write_frame(&f.frames()).unwrap_err().to_string();
    for x in expect {
        assert!(e.contains(x), "error '{e}' lacks '{x}'");
    }
    w.abort();
    assert_eq!(list_files(out.path()), Vec::<String>::new());
}

#[test]
fn nan_points_error_and_leave_no_file() {
    let clip = UsdCacheOptions {
        encoding: UsdEncoding::Usdc,
        clip_frames: Some(2),
    };
    let single = UsdCacheOptions {
        encoding: UsdEncoding::Usda,
        clip_frames: None,
    };
    for opts in [clip, single] {
        bad_frame_leaves_nothing(
            opts,
            |f| f.points[0][5][2] = f32::NAN,
            &["cache.usdc", "frame 3", "'points'", "element 5"],
        );
    }
}

#[test]
fn topology_change_errors_and_leaves_no_file() {
    let opts = UsdCacheOptions {
        encoding: UsdEncoding::Usdc,
        clip_frames: Some(2),
    };
    bad_frame_leaves_nothing(
        opts,
        |f| f.points[1].push([0.0; 3]),
        &["frame 3", "'body'", "'points'", "expected 20"],
    );
    bad_frame_leaves_nothing(opts, |f| f.normals[0] = None, &["frame 3", "'normals'"]);
}

#[test]
fn dropping_an_unfinished_writer_removes_everything() {
    let out = tempfile::tempdir().unwrap();
    let meta = two_mesh_meta(0, 30.0);
    let opts = UsdCacheOptions {
        encoding: UsdEncoding::Usdc,
        clip_frames: Some(2),
    };
    let mut w = UsdCacheWriter::create(&out.path().join("c.usdc"), &meta, opts).unwrap();
    for f in 0..5 {
        w.write_frame(&FrameData::new(&meta, f).frames()).unwrap();
    }
    assert!(
        list_files(out.path()).iter().any(|f| f.ends_with("chunk_00001.usdc")),
        "chunks complete on the way"
    );
    drop(w);
    assert_eq!(list_files(out.path()), Vec::<String>::new());
}

#[test]
fn unwritable_path_is_a_clear_error() {
    let meta = two_mesh_meta(0, 30.0);
    for clip_frames in [None, Some(3)] {
        let opts = UsdCacheOptions {
            encoding: UsdEncoding::Usdc,
            clip_frames,
        };
        let e = UsdCacheWriter::create(Path::new("/proc/drape-no/cache.usdc"), &meta, opts)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("/proc/drape-no/cache"), "{e}");
    }
}

/// Writes 10k-point frames into `dir` until the file system refuses, in single-layer and clip mode;
/// the error must be an I/O error naming the file, and nothing may be left in `dir`.
fn fill_until_error(dir: &Path) -> Vec<drape_formats::cache::CacheError> {
    let meta = two_mesh_meta(0, 30.0);
    let big = CacheMeta {
        meshes: vec![MeshDesc {
            topology: grid(100, 100),
            ..meta.meshes[1].clone()
        }],
        ..meta
    };
    let pts = frame_points(10_000, 0, 1);
    let mut errors = Vec::new();
    for clip_frames in [None, Some(4)] {
        let stage = dir.join("cache.usdc");
        let opts = UsdCacheOptions {
            encoding: UsdEncoding::Usdc,
            clip_frames,
        };
        let mut w: Box<dyn AnimatedMeshWriter> = Box::new(UsdCacheWriter::create(&stage, &big, opts).unwrap());
        let err = (0..200).find_map(|_| w.write_frame(&[MeshFrame::points(&pts)]).err());
        let e = match err {
            Some(e) => {
                // The writer is poisoned: more frames and finish are refused, naming the failed frame.
                let again = w.write_frame(&[MeshFrame::points(&pts)]).unwrap_err().to_string();
                assert!(again.contains("earlier write failed"), "{again}");
                w.abort();
                e
            }
            None => w.finish().unwrap_err(),
        };
        assert!(e.to_string().contains("cache"), "{e}");
        assert!(matches!(e, CacheError::Io { .. } | CacheError::FrameIo { .. }), "{e:?}");
        eprintln!("full disk ({clip_frames:?}): {e}");
        assert_eq!(list_files(dir), Vec::<String>::new());
        errors.push(e);
    }
    errors
}

/// Unmounts the tiny tmpfs even when an assertion fails.
struct Mount(std::path::PathBuf);

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// A full disk, two ways. Always: the test binary re-runs itself under `ulimit -f` with SIGXFSZ ignored,
/// so writes past 512 KiB fail with EFBIG, through the same write path a full device takes. Where this
/// user may mount (root in CI containers usually may): a 256 KiB tmpfs, real ENOSPC.
#[test]
fn full_disk_is_an_error_and_leaves_no_file() {
    if let Ok(dir) = std::env::var("DRAPE_FULL_DISK_CHILD") {
        fill_until_error(Path::new(&dir));
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let exe = std::env::current_exe().unwrap();
    let st = Command::new("sh")
        .args(["-c", "trap '' XFSZ; ulimit -f 512; exec \"$0\" \"$@\""])
        .arg(exe)
        .args([
            "--exact",
            "full_disk_is_an_error_and_leaves_no_file",
            "--test-threads=1",
            "--nocapture",
        ])
        .env("DRAPE_FULL_DISK_CHILD", dir.path())
        .status()
        .unwrap();
    assert!(st.success(), "child run failed");

    let tiny = tempfile::tempdir().unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=256k", "tmpfs"])
        .arg(tiny.path())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if mounted {
        let _m = Mount(tiny.path().to_path_buf());
        for e in fill_until_error(tiny.path()) {
            let os = match &e {
                CacheError::Io { source, .. } | CacheError::FrameIo { source, .. } => source.raw_os_error(),
                _ => None,
            };
            assert_eq!(os, Some(28), "expected ENOSPC: {e}");
        }
    } else {
        eprintln!("note: cannot mount a tmpfs here; the full disk is covered by the EFBIG run only");
    }
}

#[test]
fn zero_frames_is_an_error_not_an_empty_cache() {
    let out = tempfile::tempdir().unwrap();
    let meta = two_mesh_meta(0, 30.0);
    let w = UsdCacheWriter::create(
        &out.path().join("c.usdc"),
        &meta,
        UsdCacheOptions {
            encoding: UsdEncoding::Usdc,
            clip_frames: None,
        },
    );
    let e = Box::new(w.unwrap()).finish().unwrap_err().to_string();
    assert!(e.contains("no frame"), "{e}");
    assert_eq!(fs::read_dir(out.path()).unwrap().count(), 0);
}

/// The reference check must be able to fail: one flipped bit in one expected sample is caught.
#[test]
fn usd_check_detects_a_flipped_bit() {
    let out = tempfile::tempdir().unwrap();
    let side_dir = tempfile::tempdir().unwrap();
    let stage = out.path().join("cache.usdc");
    let meta = two_mesh_meta(0, 30.0);
    let frames: Vec<FrameData> = (0..3).map(|f| FrameData::new(&meta, f)).collect();
    write_cache(
        &stage,
        &meta,
        &frames,
        UsdCacheOptions {
            encoding: UsdEncoding::Usdc,
            clip_frames: None,
        },
    );
    let side = write_usd_sidecar(side_dir.path(), &stage, &meta, &frames, None);
    let bin = side_dir.path().join("samples.bin");
    let mut b = fs::read(&bin).unwrap();
    let k = b.len() / 2;
    b[k] ^= 0x01;
    fs::write(&bin, b).unwrap();
    let o = Command::new(python())
        .arg(repo_root().join("tests/validators/usd_check.py"))
        .arg(&side)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&o.stdout);
    assert!(!o.status.success() && report.contains("values differ"), "{report}");
}

fn peak_rss_kb() -> u64 {
    let s = fs::read_to_string("/proc/self/status").unwrap();
    let line = s.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// Memory does not grow with the sequence: in a child process running only this test, the peak RSS
/// after 1000 frames of 10k points (240 MB of samples; keeping frames would add ~200 MB) is within
/// 8 MB of the peak after 100 frames, for one layer and for value clips.
#[test]
fn memory_does_not_grow_with_frames() {
    if let Ok(dir) = std::env::var("DRAPE_MEMORY_CHILD") {
        let dir = Path::new(&dir);
        let meta = two_mesh_meta(0, 30.0);
        let big = CacheMeta {
            meshes: vec![MeshDesc {
                topology: grid(100, 100),
                has_normals: true,
                ..meta.meshes[1].clone()
            }],
            ..meta
        };
        let pts = frame_points(10_000, 0, 1);
        let nrm = unit_normals(10_000, 0);
        for clip_frames in [None, Some(100)] {
            let opts = UsdCacheOptions {
                encoding: UsdEncoding::Usdc,
                clip_frames,
            };
            let stage = dir.join(format!("m{}.usdc", clip_frames.is_some()));
            let mut w: Box<dyn AnimatedMeshWriter> = Box::new(UsdCacheWriter::create(&stage, &big, opts).unwrap());
            let mut warm = 0;
            for f in 0..1000 {
                w.write_frame(&[MeshFrame {
                    points: &pts,
                    normals: Some(&nrm),
                    velocities: None,
                }])
                .unwrap();
                if f == 100 {
                    warm = peak_rss_kb();
                }
            }
            w.finish().unwrap();
            let grown = peak_rss_kb() - warm;
            eprintln!("clip_frames {clip_frames:?}: peak RSS {warm} kB after 100 frames, +{grown} kB after 1000");
            assert!(grown < 8 * 1024, "peak RSS grew by {grown} kB");
        }
        return;
    }
    let base = if Path::new("/dev/shm").is_dir() {
        "/dev/shm".into()
    } else {
        std::env::temp_dir()
    };
    let dir = tempfile::tempdir_in(base).unwrap();
    let st = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "memory_does_not_grow_with_frames",
            "--test-threads=1",
            "--nocapture",
        ])
        .env("DRAPE_MEMORY_CHILD", dir.path())
        .status()
        .unwrap();
    assert!(st.success(), "child run failed");
}
