//! `ObjFramesSink`: one Wavefront OBJ per frame for tools that read nothing else. An output `DIR/shot.obj`
//! becomes the folder `DIR/shot/` of `shot.NNNN.obj` (motion frame numbers), garment then body as `o`
//! groups. The folder is filled under a hidden temporary name and renamed into place when complete
//! (drape_formats::atomic::AtomicDir).

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use drape_formats::atomic::AtomicDir;
use drape_pipeline::{FrameMeta, Sink, StageError};

use crate::frame::DrapedFrame;
use crate::sequence::{Sequence, output_kind};
use crate::sinks::completion::Completion;

/// An OBJ output being filled: (its folder, under a temporary name until committed; file stem).
type OpenFolder = (AtomicDir, String);

pub struct ObjFramesSink {
    pub completion: Arc<Completion>,
    /// (sequence id, its OBJ outputs).
    open: Option<(u64, Vec<OpenFolder>)>,
}

/// The folder an `.obj` output becomes.
pub fn obj_folder(out: &Path) -> PathBuf {
    out.with_extension("")
}

impl ObjFramesSink {
    pub fn new(completion: Arc<Completion>) -> ObjFramesSink {
        ObjFramesSink { completion, open: None }
    }

    fn start(seq: &Sequence) -> Result<Vec<OpenFolder>, String> {
        let mut v = Vec::new();
        for out in seq.spec.outputs.iter().filter(|p| output_kind(p) == Some("obj")) {
            let dir = obj_folder(out);
            let stem = dir
                .file_name()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "frame".into());
            // What a killed run left of this folder goes first.
            drape_formats::atomic::remove_stale_temporaries(&dir);
            v.push((AtomicDir::create(&dir).map_err(|e| e.to_string())?, stem));
        }
        Ok(v)
    }
}

fn write_obj(path: &Path, f: &DrapedFrame) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "# drape: {} frame {}", f.seq.name(), f.motion_frame)?;
    writeln!(w, "o garment")?;
    for p in &f.garment {
        writeln!(w, "v {} {} {}", p[0], p[1], p[2])?;
    }
    for n in &f.normals {
        writeln!(w, "vn {} {} {}", n[0], n[1], n[2])?;
    }
    for t in &f.seq.garment.faces {
        let [a, b, c] = t.map(|i| i + 1);
        writeln!(w, "f {a}//{a} {b}//{b} {c}//{c}")?;
    }
    if f.seq.with_body {
        let base = f.garment.len() as u32;
        writeln!(w, "o body")?;
        for p in &f.body {
            writeln!(w, "v {} {} {}", p[0], p[1], p[2])?;
        }
        for t in &f.seq.assets.model.faces {
            let [a, b, c] = t.map(|i| i + 1 + base);
            writeln!(w, "f {a} {b} {c}")?;
        }
    }
    w.into_inner().map_err(|e| e.into_error())?.sync_all()
}

impl Sink for ObjFramesSink {
    type In = DrapedFrame;

    fn write(&mut self, meta: &FrameMeta, f: &DrapedFrame) -> Result<(), StageError> {
        let seq = &f.seq;
        if self.open.as_ref().is_none_or(|(id, _)| *id != seq.id) {
            self.abort();
            let dirs = Self::start(seq).map_err(|e| StageError::new(format!("{}: {e}", seq.name())))?;
            self.open = Some((seq.id, dirs));
        }
        let (_, dirs) = self.open.as_ref().expect("set above");
        for (tmp, stem) in dirs {
            let path = tmp.path().join(format!("{stem}.{:04}.obj", f.motion_frame));
            write_obj(&path, f).map_err(|e| {
                StageError::new(format!(
                    "{}: frame {}: {}: {e}",
                    seq.name(),
                    f.motion_frame,
                    path.display()
                ))
            })?;
        }
        if meta.last {
            let (_, dirs) = self.open.take().expect("open");
            let mut files = Vec::new();
            for (tmp, _) in dirs {
                files.push(
                    tmp.commit()
                        .map_err(|e| StageError::new(format!("{}: {e}", seq.name())))?,
                );
            }
            self.completion.report(seq, files, None)?;
        }
        Ok(())
    }

    fn abort(&mut self) {
        // Dropping an uncommitted folder removes it.
        self.open.take();
    }
}
