//! Write-to-temporary-then-rename, so no reader ever sees a half-written file under its final name
//! (DESIGN.md §1: "sinks never leave a half-written file under the final name").

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use super::error::{CacheError, CacheResult};

/// 1 MiB buffer: large array writes bypass it anyway, small structural writes batch up.
const BUFFER_BYTES: usize = 1 << 20;

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// A file that exists only under a hidden temporary name until [`AtomicFile::commit`].
/// Dropping it without committing removes the temporary.
pub(crate) struct AtomicFile {
    final_path: PathBuf,
    tmp_path: PathBuf,
    out: Option<BufWriter<File>>,
}

impl AtomicFile {
    pub(crate) fn create(final_path: &Path) -> CacheResult<Self> {
        let tmp_path = temp_name(final_path);
        let file = File::create(&tmp_path).map_err(|e| CacheError::io(final_path, "create temporary file", e))?;
        Ok(AtomicFile {
            final_path: final_path.to_path_buf(),
            tmp_path,
            out: Some(BufWriter::with_capacity(BUFFER_BYTES, file)),
        })
    }

    pub(crate) fn final_path(&self) -> &Path {
        &self.final_path
    }

    /// The buffered writer (also `Seek`, for back-patching headers).
    pub(crate) fn out(&mut self) -> &mut BufWriter<File> {
        self.out.as_mut().expect("AtomicFile used after commit")
    }

    /// Flush, fsync, rename onto the final name, fsync the directory.
    pub(crate) fn commit(mut self) -> CacheResult<PathBuf> {
        let mut out = self.out.take().expect("AtomicFile committed twice");
        let path = self.final_path.clone();
        out.flush().map_err(|e| CacheError::io(&path, "write", e))?;
        let file = out
            .into_inner()
            .map_err(|e| CacheError::io(&path, "write", e.into_error()))?;
        file.sync_all().map_err(|e| CacheError::io(&path, "fsync", e))?;
        drop(file);
        fs::rename(&self.tmp_path, &path).map_err(|e| CacheError::io(&path, "rename temporary file", e))?;
        sync_parent(&path);
        Ok(path)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.out.take().is_some() {
            let _ = fs::remove_file(&self.tmp_path);
        }
    }
}

/// `dir/.name.<pid>.<n>.tmp`: same directory (rename stays atomic), hidden, unique per writer.
pub(crate) fn temp_name(final_path: &Path) -> PathBuf {
    let name = final_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    final_path.with_file_name(format!(".{name}.{}.{n}.tmp", std::process::id()))
}

/// Remove the temporaries of `final_path` that a process no longer running left (a run killed with
/// SIGKILL cannot clean up after itself; the next one writing the same file does): names
/// `.NAME.PID.N.tmp` beside it whose PID is not alive. Returns how many were removed. Where liveness
/// cannot be told (no `/proc`), nothing is removed.
pub fn remove_stale_temporaries(final_path: &Path) -> usize {
    let (Some(dir), Some(name)) = (final_path.parent(), final_path.file_name()) else {
        return 0;
    };
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let prefix = format!(".{}.", name.to_string_lossy());
    remove_stale(dir, |file| file.starts_with(&prefix))
}

/// [`remove_stale_temporaries`] for every temporary in `dir` (a cache's own folder, as USD value
/// clips have).
pub fn remove_stale_temporaries_in(dir: &Path) -> usize {
    remove_stale(dir, |_| true)
}

fn remove_stale(dir: &Path, ours: impl Fn(&str) -> bool) -> usize {
    if !Path::new("/proc/self").exists() {
        return 0;
    }
    let Ok(rd) = fs::read_dir(dir) else { return 0 };
    let mut removed = 0;
    for e in rd.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        if !file.starts_with('.') || !ours(&file) {
            continue;
        }
        // `.NAME.PID.N.tmp`: the PID is the second number from the end.
        let Some(stem) = file.strip_suffix(".tmp") else {
            continue;
        };
        let mut parts = stem.rsplit('.');
        let (Some(n), Some(pid)) = (parts.next(), parts.next()) else {
            continue;
        };
        let (Ok(_), Ok(pid)) = (n.parse::<u64>(), pid.parse::<u32>()) else {
            continue;
        };
        let alive = pid == std::process::id() || Path::new(&format!("/proc/{pid}")).exists();
        if !alive && fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Make the rename durable. Best effort: some file systems refuse to open directories.
pub(crate) fn sync_parent(path: &Path) {
    if let Some(dir) = path.parent() {
        let dir = if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        };
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_under_final_name_until_commit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.bin");
        let mut f = AtomicFile::create(&path).unwrap();
        f.out().write_all(b"hello").unwrap();
        assert!(!path.exists());
        f.commit().unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"hello");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1, "temporary left behind");
    }

    #[test]
    fn drop_removes_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.bin");
        let mut f = AtomicFile::create(&path).unwrap();
        f.out().write_all(b"partial").unwrap();
        drop(f);
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn unwritable_directory_is_an_error_naming_the_file() {
        let err = AtomicFile::create(Path::new("/nonexistent-dir/x.usdc")).err().unwrap();
        assert!(err.to_string().contains("/nonexistent-dir/x.usdc"), "{err}");
    }
}
