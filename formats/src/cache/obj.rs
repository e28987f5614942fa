//! A folder of Wavefront OBJs, one per frame, for tools that read nothing else: the output
//! `DIR/shot.obj` becomes the folder `DIR/shot/` holding `shot.NNNN.obj` (NNNN the frame number from
//! `CacheMeta::start_frame`). Each file holds every mesh of the cache as an `o NAME` group: `v`
//! (metres), `vt` where the mesh has UVs, `vn` where the frame has normals, then its faces.
//!
//! The folder is filled under a hidden temporary name and renamed into place by `finish`
//! ([`AtomicDir`]): an error or `abort` leaves no folder under the final name. Memory is one frame.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::error::{CacheError, CacheResult};
use super::mesh::{AnimatedMeshWriter, CacheMeta, MeshFrame, UvSet, validate_frames};
use crate::atomic::AtomicDir;

/// The folder an `.obj` output becomes: the path without its extension.
pub fn obj_folder(out: &Path) -> PathBuf {
    out.with_extension("")
}

/// The first entry of the output's existing folder that is not one of its own frames
/// (`STEM.NNNN.obj`), if any. The folder is replaced whole when the sequence is complete, so a
/// folder holding anything else (`--out shots.obj` with a `shots/` of the user's files, or the
/// garment OBJ being draped) would be lost: such an output is refused.
pub fn foreign_entry(out: &Path) -> Option<PathBuf> {
    let folder = obj_folder(out);
    let stem = folder.file_name()?.to_string_lossy().into_owned();
    let own = |name: &str| {
        name.strip_prefix(&stem)
            .and_then(|r| r.strip_prefix('.'))
            .and_then(|r| r.strip_suffix(".obj"))
            .is_some_and(|n| {
                let digits = n.strip_prefix('-').unwrap_or(n);
                !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit())
            })
    };
    let entries = std::fs::read_dir(&folder).ok()?;
    entries
        .flatten()
        .find(|e| !(own(&e.file_name().to_string_lossy()) && e.file_type().is_ok_and(|t| t.is_file())))
        .map(|e| e.path())
}

/// Streams frames into a folder of OBJs.
pub struct ObjSequenceWriter {
    dir: Option<AtomicDir>,
    /// File stem of every frame (the folder's name).
    stem: String,
    meta: CacheMeta,
    frames: u64,
    failed: Option<u64>,
}

impl ObjSequenceWriter {
    pub fn create(path: &Path, meta: &CacheMeta) -> CacheResult<Self> {
        meta.validate(path)?;
        let folder = obj_folder(path);
        let stem = folder
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .filter(|s| !s.is_empty())
            .ok_or_else(|| CacheError::invalid(path, "path", "an OBJ output needs a file name"))?;
        // What a killed run left of this folder goes first.
        crate::atomic::remove_stale_temporaries(&folder);
        if let Some(other) = foreign_entry(path) {
            return Err(CacheError::invalid(
                path,
                "path",
                format!(
                    "its folder {} holds {}, which is not one of its frames: an OBJ sequence replaces its folder whole (name another output)",
                    folder.display(),
                    other.display()
                ),
            ));
        }
        Ok(ObjSequenceWriter {
            dir: Some(AtomicDir::create(&folder)?),
            stem,
            meta: meta.clone(),
            frames: 0,
            failed: None,
        })
    }

    fn write_file(&self, path: &Path, frames: &[MeshFrame<'_>], number: i64) -> std::io::Result<()> {
        let mut w = BufWriter::new(File::create(path)?);
        writeln!(w, "# {} frame {number}", self.meta.root_name)?;
        for (k, v) in &self.meta.provenance {
            writeln!(w, "# {k}: {}", v.replace(['\n', '\r'], " "))?;
        }
        // OBJ indices are 1-based and global over the file.
        let (mut v0, mut vt0) = (1u64, 1u64);
        for (desc, f) in self.meta.meshes.iter().zip(frames) {
            let t = &desc.topology;
            writeln!(w, "o {}", desc.name)?;
            for p in f.points {
                writeln!(w, "v {} {} {}", p[0], p[1], p[2])?;
            }
            // Per corner: a texture coordinate index, relative to this mesh's `vt` block.
            let corner_uv: Option<Vec<u64>> = match &t.uvs {
                None => None,
                Some(UvSet::Vertex(uv)) => {
                    for u in uv {
                        writeln!(w, "vt {} {}", u[0], u[1])?;
                    }
                    Some(t.face_vertex_indices.iter().map(|&i| i as u64).collect())
                }
                Some(UvSet::FaceVarying { values, indices }) => {
                    for u in values {
                        writeln!(w, "vt {} {}", u[0], u[1])?;
                    }
                    Some(indices.iter().map(|&i| i as u64).collect())
                }
            };
            if let Some(n) = f.normals {
                for n in n {
                    writeln!(w, "vn {} {} {}", n[0], n[1], n[2])?;
                }
            }
            let mut corner = 0usize;
            for &count in &t.face_vertex_counts {
                w.write_all(b"f")?;
                for _ in 0..count {
                    let v = t.face_vertex_indices[corner] as u64 + v0;
                    match (&corner_uv, f.normals.is_some()) {
                        (Some(uv), true) => write!(w, " {v}/{}/{v}", uv[corner] + vt0)?,
                        (Some(uv), false) => write!(w, " {v}/{}", uv[corner] + vt0)?,
                        (None, true) => write!(w, " {v}//{v}")?,
                        (None, false) => write!(w, " {v}")?,
                    }
                    corner += 1;
                }
                w.write_all(b"\n")?;
            }
            v0 += t.num_points as u64;
            vt0 += match &t.uvs {
                None => 0,
                Some(UvSet::Vertex(uv)) => uv.len() as u64,
                Some(UvSet::FaceVarying { values, .. }) => values.len() as u64,
            };
        }
        w.into_inner().map_err(|e| e.into_error())?.sync_all()
    }
}

impl AnimatedMeshWriter for ObjSequenceWriter {
    fn write_frame(&mut self, frames: &[MeshFrame<'_>]) -> CacheResult<()> {
        let dir = self.dir.as_ref().expect("writer open");
        let final_dir = dir.final_path().to_path_buf();
        if let Some(f) = self.failed {
            return Err(CacheError::failed_earlier(&final_dir, f));
        }
        validate_frames(&final_dir, self.frames, &self.meta, frames)?;
        let number = self.meta.start_frame + self.frames as i64;
        let name = format!("{}.{number:04}.obj", self.stem);
        let path = dir.path().join(&name);
        self.write_file(&path, frames, number).map_err(|e| {
            self.failed = Some(self.frames);
            CacheError::io(final_dir.join(&name), "write", e).at_frame(self.frames, "points")
        })?;
        self.frames += 1;
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> CacheResult<Vec<PathBuf>> {
        let dir = self.dir.take().expect("writer open");
        if let Some(f) = self.failed {
            return Err(CacheError::failed_earlier(dir.final_path(), f));
        }
        if self.frames == 0 {
            return Err(CacheError::invalid(dir.final_path(), "frames", "no frame was written"));
        }
        Ok(vec![dir.commit()?])
    }

    /// Dropping the uncommitted folder removes it.
    fn abort(self: Box<Self>) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cache::mesh::{MeshDesc, MeshTopology};

    fn meta(uvs: Option<UvSet>) -> CacheMeta {
        CacheMeta {
            root_name: "Drape".into(),
            provenance: vec![("motion".into(), "walk.txt".into())],
            fps: 30.0,
            start_frame: 7,
            meshes: vec![
                MeshDesc {
                    name: "garment".into(),
                    topology: MeshTopology {
                        uvs,
                        ..MeshTopology::triangles(3, &[[0, 1, 2]])
                    },
                    has_normals: true,
                    has_velocities: false,
                },
                MeshDesc {
                    name: "body".into(),
                    topology: MeshTopology::triangles(4, &[[0, 1, 2], [0, 2, 3]]),
                    has_normals: false,
                    has_velocities: false,
                },
            ],
        }
    }

    /// The second mesh's faces index past the first mesh's points and UVs; frames are numbered from
    /// `start_frame`; the folder appears only at `finish`.
    #[test]
    fn frames_are_numbered_files_with_global_indices() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("shot.obj");
        let uv = UvSet::FaceVarying {
            values: vec![[0.0, 0.0], [1.0, 0.0], [0.5, 1.0], [0.25, 0.25]],
            indices: vec![3, 1, 2],
        };
        let mut w = ObjSequenceWriter::create(&out, &meta(Some(uv))).unwrap();
        let g = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let n = [[0.0, 0.0, 1.0]; 3];
        let b = [[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [1.0, 1.0, 2.0], [0.0, 1.0, 2.0]];
        for _ in 0..2 {
            w.write_frame(&[
                MeshFrame {
                    normals: Some(&n),
                    ..MeshFrame::points(&g)
                },
                MeshFrame::points(&b),
            ])
            .unwrap();
        }
        assert!(!d.path().join("shot").exists(), "the folder appears only when complete");
        let files = Box::new(w).finish().unwrap();
        assert_eq!(files, vec![d.path().join("shot")]);
        let mut names: Vec<_> = std::fs::read_dir(d.path().join("shot"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        assert_eq!(names, ["shot.0007.obj", "shot.0008.obj"]);
        let text = std::fs::read_to_string(d.path().join("shot/shot.0008.obj")).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert!(
            lines.contains(&"# Drape frame 8") && lines.contains(&"# motion: walk.txt"),
            "{text}"
        );
        let faces: Vec<&str> = lines.iter().copied().filter(|l| l.starts_with("f ")).collect();
        assert_eq!(faces, ["f 1/4/1 2/2/2 3/3/3", "f 4 5 6", "f 4 6 7"]);
        assert_eq!(lines.iter().filter(|l| l.starts_with("vt ")).count(), 4);
        assert_eq!(lines.iter().filter(|l| l.starts_with("vn ")).count(), 3);
        assert_eq!(lines.iter().filter(|l| l.starts_with("v ")).count(), 7);
    }

    /// An OBJ sequence replaces its folder whole: one that holds anything but its own frames (the
    /// user's files, a sub-folder) is refused and left as it was; its own older frames are not.
    #[test]
    fn a_folder_of_other_files_is_refused_and_kept() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("shot.obj");
        let folder = d.path().join("shot");
        std::fs::create_dir(&folder).unwrap();
        for own in ["shot.0007.obj", "shot.-002.obj"] {
            std::fs::write(folder.join(own), "# old frame").unwrap();
        }
        assert_eq!(foreign_entry(&out), None);
        assert!(ObjSequenceWriter::create(&out, &meta(None)).is_ok());
        for other in [
            "mine.txt",
            "shot.obj",
            "shot.12a.obj",
            "other.0001.obj",
            "shot.0001.obj.bak",
        ] {
            std::fs::write(folder.join(other), "keep").unwrap();
            assert_eq!(foreign_entry(&out), Some(folder.join(other)), "{other}");
            let e = ObjSequenceWriter::create(&out, &meta(None))
                .err()
                .expect("refused")
                .to_string();
            assert!(e.contains(other) && e.contains("replaces its folder whole"), "{e}");
            assert_eq!(std::fs::read_to_string(folder.join(other)).unwrap(), "keep");
            std::fs::remove_file(folder.join(other)).unwrap();
        }
        std::fs::create_dir(folder.join("shot.0009.obj")).unwrap();
        assert_eq!(
            foreign_entry(&out),
            Some(folder.join("shot.0009.obj")),
            "a folder is not a frame"
        );
    }

    #[test]
    fn abort_and_bad_frames_leave_no_folder() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("shot.obj");
        let mut w = Box::new(ObjSequenceWriter::create(&out, &meta(None)).unwrap());
        let g = [[0.0, 0.0, 0.0], [f32::NAN, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let n = [[0.0, 0.0, 1.0]; 3];
        let b = [[0.0; 3]; 4];
        let e = w
            .write_frame(&[
                MeshFrame {
                    normals: Some(&n),
                    ..MeshFrame::points(&g)
                },
                MeshFrame::points(&b),
            ])
            .unwrap_err()
            .to_string();
        assert!(e.contains("points") && e.contains("garment"), "{e}");
        w.abort();
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0, "nothing left");
        let w = Box::new(ObjSequenceWriter::create(&out, &meta(None)).unwrap());
        assert!(w.finish().is_err(), "no frame, no folder");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
    }
}
