//! Point Cache 2 (.pc2, float32) read and write, and CLOTH3D's float16 variant (.pc16) read.
//!
//! Layout (little endian), as published with the 3ds Max PointCache2 format and used by Blender's
//! mesh-cache modifier and the CLOTH3D starter kit:
//!
//! ```text
//! char[12] "POINTCACHE2\0" | i32 version = 1 | i32 numPoints | f32 startFrame | f32 sampleRate | i32 numSamples
//! then numSamples × numPoints × [x, y, z]   (f32 for .pc2, IEEE half for .pc16)
//! ```
//!
//! `sampleRate` is the frame step between samples (1 = every frame), not frames per second. The writer
//! streams frames to the file and patches `numSamples` at `finish`: memory is one header.

use std::fs;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::error::{CacheError, CacheResult};
use super::mesh::{AnimatedMeshWriter, CacheMeta, MeshFrame, validate_frames};
use crate::atomic::AtomicFile;

pub const SIGNATURE: &[u8; 12] = b"POINTCACHE2\0";
pub const HEADER_BYTES: usize = 32;

/// A whole point cache in memory: `frames [numSamples][numPoints][3]`, metres as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct Pc2Cache {
    pub start_frame: f32,
    pub sample_rate: f32,
    pub num_points: usize,
    pub frames: Vec<Vec<[f32; 3]>>,
}

fn header(num_points: u32, start_frame: f32, sample_rate: f32, num_samples: u32) -> [u8; HEADER_BYTES] {
    let mut h = [0u8; HEADER_BYTES];
    h[..12].copy_from_slice(SIGNATURE);
    h[12..16].copy_from_slice(&1i32.to_le_bytes());
    h[16..20].copy_from_slice(&num_points.to_le_bytes());
    h[20..24].copy_from_slice(&start_frame.to_le_bytes());
    h[24..28].copy_from_slice(&sample_rate.to_le_bytes());
    h[28..32].copy_from_slice(&num_samples.to_le_bytes());
    h
}

/// Reads a .pc2 (float32) file.
pub fn read_pc2(path: &Path) -> CacheResult<Pc2Cache> {
    read(path, 4)
}

/// Reads a .pc16 (float16, CLOTH3D) file, widening to f32.
pub fn read_pc16(path: &Path) -> CacheResult<Pc2Cache> {
    read(path, 2)
}

fn read(path: &Path, bytes_per_float: usize) -> CacheResult<Pc2Cache> {
    let data = fs::read(path).map_err(|e| CacheError::io(path, "read", e))?;
    let bad = |field, message: String| CacheError::Format {
        path: path.into(),
        field,
        message,
    };
    if data.len() < HEADER_BYTES || &data[..12] != SIGNATURE {
        return Err(bad("signature", "not a POINTCACHE2 file".into()));
    }
    let i32_at = |o: usize| i32::from_le_bytes(data[o..o + 4].try_into().unwrap());
    let f32_at = |o: usize| f32::from_le_bytes(data[o..o + 4].try_into().unwrap());
    let version = i32_at(12);
    if version != 1 {
        return Err(bad("version", format!("expected 1, got {version}")));
    }
    let (n_points, n_samples) = (i32_at(16), i32_at(28));
    if n_points < 0 || n_samples < 0 {
        return Err(bad(
            "numPoints",
            format!("negative counts {n_points} points, {n_samples} samples"),
        ));
    }
    let (np, ns) = (n_points as usize, n_samples as usize);
    let want = HEADER_BYTES as u64 + np as u64 * ns as u64 * 3 * bytes_per_float as u64;
    if data.len() as u64 != want {
        return Err(bad(
            "numSamples",
            format!("header implies {want} bytes, file has {}", data.len()),
        ));
    }
    let body = &data[HEADER_BYTES..];
    let value = |i: usize| -> f32 {
        if bytes_per_float == 4 {
            f32::from_le_bytes(body[4 * i..4 * i + 4].try_into().unwrap())
        } else {
            half::f16::from_le_bytes([body[2 * i], body[2 * i + 1]]).to_f32()
        }
    };
    let frames = (0..ns)
        .map(|s| {
            (0..np)
                .map(|p| std::array::from_fn(|k| value((s * np + p) * 3 + k)))
                .collect()
        })
        .collect();
    Ok(Pc2Cache {
        start_frame: f32_at(20),
        sample_rate: f32_at(24),
        num_points: np,
        frames,
    })
}

/// Streams one mesh's points to a .pc2 file.
pub struct Pc2Writer {
    file: Option<AtomicFile>,
    meta: CacheMeta,
    samples: u32,
    /// Frame at which a write failed (the file is in an unknown state; only `abort` is left).
    failed: Option<u64>,
}

impl Pc2Writer {
    /// `meta` must hold exactly one mesh; its `start_frame` becomes the header's startFrame.
    pub fn create(path: &Path, meta: &CacheMeta) -> CacheResult<Self> {
        meta.validate(path)?;
        if meta.meshes.len() != 1 {
            return Err(CacheError::invalid(
                path,
                "meshes",
                format!("PC2 holds one mesh, got {}", meta.meshes.len()),
            ));
        }
        let n = meta.meshes[0].topology.num_points;
        let n = u32::try_from(n).ok().filter(|&n| n <= i32::MAX as u32);
        let n = n.ok_or_else(|| CacheError::invalid(path, "numPoints", "more than 2^31 points"))?;
        let mut file = AtomicFile::create(path)?;
        file.out()
            .write_all(&header(n, meta.start_frame as f32, 1.0, 0))
            .map_err(|e| CacheError::io(path, "write", e))?;
        Ok(Pc2Writer {
            file: Some(file),
            meta: meta.clone(),
            samples: 0,
            failed: None,
        })
    }
}

impl AnimatedMeshWriter for Pc2Writer {
    fn write_frame(&mut self, frames: &[MeshFrame<'_>]) -> CacheResult<()> {
        let file = self.file.as_mut().expect("writer open");
        if let Some(f) = self.failed {
            return Err(CacheError::failed_earlier(file.final_path(), f));
        }
        validate_frames(file.final_path(), self.samples as u64, &self.meta, frames)?;
        if self.samples == i32::MAX as u32 {
            return Err(CacheError::invalid(
                file.final_path(),
                "numSamples",
                "more than 2^31 samples",
            ));
        }
        let path = file.final_path().to_path_buf();
        file.out()
            .write_all(bytemuck::cast_slice(frames[0].points))
            .map_err(|e| {
                self.failed = Some(self.samples as u64);
                CacheError::io(&path, "write", e).at_frame(self.samples as u64, "points")
            })?;
        self.samples += 1;
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> CacheResult<Vec<PathBuf>> {
        let mut file = self.file.take().expect("writer open");
        let path = file.final_path().to_path_buf();
        if let Some(f) = self.failed {
            return Err(CacheError::failed_earlier(&path, f));
        }
        if self.samples == 0 {
            return Err(CacheError::invalid(&path, "numSamples", "no frame was written"));
        }
        let out = file.out();
        out.seek(SeekFrom::Start(28))
            .map_err(|e| CacheError::io(&path, "seek", e))?;
        out.write_all(&self.samples.to_le_bytes())
            .map_err(|e| CacheError::io(&path, "write", e))?;
        Ok(vec![file.commit()?])
    }

    fn abort(self: Box<Self>) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cache::mesh::{MeshDesc, MeshTopology};

    fn meta(n: usize) -> CacheMeta {
        CacheMeta {
            root_name: "Root".into(),
            provenance: vec![],
            fps: 30.0,
            start_frame: 5,
            meshes: vec![MeshDesc {
                name: "garment".into(),
                topology: MeshTopology::triangles(n, &[[0, 1, 2]]),
                has_normals: false,
                has_velocities: false,
            }],
        }
    }

    fn frames(n_frames: usize) -> Vec<Vec<[f32; 3]>> {
        (0..n_frames)
            .map(|f| {
                (0..3)
                    .map(|p| [f as f32 * 0.25, p as f32, -1.5 + p as f32 * 0.125])
                    .collect()
            })
            .collect()
    }

    #[test]
    fn header_bytes_match_the_published_layout() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.pc2");
        let mut w: Box<dyn AnimatedMeshWriter> = Box::new(Pc2Writer::create(&path, &meta(3)).unwrap());
        for f in frames(4) {
            w.write_frame(&[MeshFrame::points(&f)]).unwrap();
        }
        w.finish().unwrap();
        let b = fs::read(&path).unwrap();
        // Hand-assembled expectation, independent of `header()`.
        let mut want = b"POINTCACHE2\0".to_vec();
        want.extend([1, 0, 0, 0, 3, 0, 0, 0]);
        want.extend(5.0f32.to_le_bytes());
        want.extend(1.0f32.to_le_bytes());
        want.extend([4, 0, 0, 0]);
        assert_eq!(&b[..32], &want[..]);
        assert_eq!(b.len(), 32 + 4 * 3 * 3 * 4);
        // First coordinate of frame 1, point 2 sits at 32 + ((1*3 + 2)*3)*4.
        assert_eq!(f32::from_le_bytes(b[92..96].try_into().unwrap()), 0.25);
    }

    #[test]
    fn round_trip_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.pc2");
        let fr = frames(7);
        let mut w: Box<dyn AnimatedMeshWriter> = Box::new(Pc2Writer::create(&path, &meta(3)).unwrap());
        for f in &fr {
            w.write_frame(&[MeshFrame::points(f)]).unwrap();
        }
        w.finish().unwrap();
        let c = read_pc2(&path).unwrap();
        assert_eq!((c.start_frame, c.sample_rate, c.num_points), (5.0, 1.0, 3));
        assert_eq!(c.frames, fr);
    }

    #[test]
    fn pc16_reads_half_floats() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.pc16");
        let vals = [0.5f32, -1.25, 2.0, 0.099975586, 1.0, -0.0];
        let mut b = header(2, 0.0, 1.0, 1).to_vec();
        for v in vals {
            b.extend(half::f16::from_f32(v).to_le_bytes());
        }
        fs::write(&path, &b).unwrap();
        let c = read_pc16(&path).unwrap();
        assert_eq!(c.frames, vec![vec![[0.5, -1.25, 2.0], [0.099975586, 1.0, -0.0]]]);
        // A truncated file is rejected, naming the field.
        fs::write(&path, &b[..b.len() - 1]).unwrap();
        let e = read_pc16(&path).unwrap_err().to_string();
        assert!(e.contains("numSamples"), "{e}");
    }

    /// Counts as the header gives them: a negative one is refused naming the field (mutant
    /// pc2.rs:72 `<` → `==` read it as a size mismatch and refused empty caches), an empty cache
    /// (no points, or no samples) is a valid file.
    #[test]
    fn negative_counts_are_refused_and_empty_caches_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e.pc2");
        for (points, samples) in [(-1i32, 1i32), (2, -3)] {
            let mut b = header(0, 0.0, 1.0, 0).to_vec();
            b[16..20].copy_from_slice(&points.to_le_bytes());
            b[28..32].copy_from_slice(&samples.to_le_bytes());
            fs::write(&path, &b).unwrap();
            match read_pc2(&path) {
                Err(CacheError::Format { field, .. }) => assert_eq!(field, "numPoints", "{points}, {samples}"),
                other => panic!("{points} points, {samples} samples: {other:?}"),
            }
        }
        for (points, samples) in [(0u32, 4u32), (3, 0)] {
            fs::write(&path, header(points, 1.0, 1.0, samples)).unwrap();
            let c = read_pc2(&path).unwrap();
            assert_eq!((c.num_points, c.frames.len()), (points as usize, samples as usize));
        }
    }

    #[test]
    fn nan_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.pc2");
        let mut w: Box<dyn AnimatedMeshWriter> = Box::new(Pc2Writer::create(&path, &meta(3)).unwrap());
        let mut f = frames(2);
        w.write_frame(&[MeshFrame::points(&f[0])]).unwrap();
        f[1][2][1] = f32::NAN;
        let e = w.write_frame(&[MeshFrame::points(&f[1])]).unwrap_err().to_string();
        assert!(
            e.contains("frame 1") && e.contains("points") && e.contains("d.pc2"),
            "{e}"
        );
        w.abort();
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
