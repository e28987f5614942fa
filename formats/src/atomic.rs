//! Every file drape writes goes through here: written under a hidden temporary name beside its final
//! one, flushed, fsynced, renamed into place and the directory fsynced, so no reader (a farm's next task,
//! a DCC tool, a resumed run) ever sees a half-written file under a final name (DESIGN.md §1), and a
//! full disk or a kill leaves at most a temporary that the next writer of the same file removes.
//!
//! One temporary-name scheme for every crate: `.NAME.PID.N.tmp` (hidden; the writer's PID, so a later
//! process can tell a dead writer's leftovers from a live one's; N, so one process can hold several).
//! Folders written as a whole (an OBJ sequence, a training checkpoint) use the same scheme through
//! [`AtomicDir`].

use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// 1 MiB buffer: large array writes bypass it anyway, small structural writes batch up.
const BUFFER_BYTES: usize = 1 << 20;

/// The longest file name common file systems take (ext4, XFS, btrfs, APFS, NTFS: 255 bytes).
pub const MAX_NAME_BYTES: usize = 255;

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// The temporaries this process has open (files and folders), for [`remove_live_temporaries`].
static LIVE: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn live() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

fn track(tmp: &Path) {
    live().push(tmp.to_path_buf());
}

fn untrack(tmp: &Path) {
    let mut l = live();
    if let Some(i) = l.iter().rposition(|p| p == tmp) {
        l.swap_remove(i);
    }
}

/// Removes every temporary this process has open: for a command that exits at once on a signal
/// (no writer gets to drop), so that SIGINT or SIGTERM leaves nothing behind (a rerun would remove
/// it too, but only when it writes the same file). Returns how many were removed.
pub fn remove_live_temporaries() -> usize {
    remove_live_where(|_| true)
}

fn remove_live_where(which: impl Fn(&Path) -> bool) -> usize {
    let mut l = live();
    let (gone, kept): (Vec<PathBuf>, Vec<PathBuf>) = std::mem::take(&mut *l).into_iter().partition(|p| which(p));
    *l = kept;
    drop(l);
    gone.iter()
        .filter(|p| {
            if p.is_dir() {
                fs::remove_dir_all(p).is_ok()
            } else {
                fs::remove_file(p).is_ok()
            }
        })
        .count()
}

/// An OS-level failure writing `path`: what was being done, and the OS's reason.
#[derive(Debug, thiserror::Error)]
#[error("{}: {what}: {source}", path.display())]
pub struct WriteError {
    pub path: PathBuf,
    pub what: &'static str,
    #[source]
    pub source: io::Error,
}

impl WriteError {
    pub fn new(path: impl Into<PathBuf>, what: &'static str, source: io::Error) -> Self {
        WriteError {
            path: path.into(),
            what,
            source,
        }
    }
}

/// A file that exists only under a hidden temporary name until [`AtomicFile::commit`]. Dropping it
/// without committing removes the temporary.
pub struct AtomicFile {
    final_path: PathBuf,
    tmp_path: PathBuf,
    out: Option<BufWriter<File>>,
    done: bool,
}

impl AtomicFile {
    /// Opens the temporary for writing through [`AtomicFile::out`].
    pub fn create(final_path: &Path) -> Result<Self, WriteError> {
        let mut f = Self::reserve(final_path);
        let file = File::create(&f.tmp_path).map_err(|e| WriteError::new(final_path, "create temporary file", e))?;
        f.out = Some(BufWriter::with_capacity(BUFFER_BYTES, file));
        Ok(f)
    }

    /// Only names the temporary, for a library that writes to a path itself (it writes
    /// [`AtomicFile::tmp_path`], then [`AtomicFile::commit`] syncs and renames it).
    pub fn reserve(final_path: &Path) -> Self {
        let tmp_path = temp_name(final_path);
        track(&tmp_path);
        AtomicFile {
            final_path: final_path.to_path_buf(),
            tmp_path,
            out: None,
            done: false,
        }
    }

    pub fn final_path(&self) -> &Path {
        &self.final_path
    }

    pub fn tmp_path(&self) -> &Path {
        &self.tmp_path
    }

    /// The buffered writer (also `Seek`, for back-patching headers).
    ///
    /// # Panics
    /// On an [`AtomicFile::reserve`]d file, which has no writer.
    pub fn out(&mut self) -> &mut BufWriter<File> {
        self.out.as_mut().expect("AtomicFile::out on a reserved path")
    }

    /// Flush, fsync, rename onto the final name (replacing what was there), fsync the directory.
    pub fn commit(mut self) -> Result<PathBuf, WriteError> {
        self.sync()?;
        self.rename()
    }

    /// Files that belong together (a garment's OBJ and its mask): every one flushed and synced
    /// before any is renamed, so a full disk or a failed write leaves the old set whole, never a
    /// new OBJ beside an old mask.
    pub fn commit_together(files: Vec<AtomicFile>) -> Result<Vec<PathBuf>, WriteError> {
        let mut files = files;
        for f in &mut files {
            f.sync()?;
        }
        files.into_iter().map(AtomicFile::rename).collect()
    }

    /// Flush and fsync the temporary (the writer closed).
    fn sync(&mut self) -> Result<(), WriteError> {
        let path = self.final_path.clone();
        let file = match self.out.take() {
            Some(mut out) => {
                out.flush().map_err(|e| WriteError::new(&path, "write", e))?;
                out.into_inner()
                    .map_err(|e| WriteError::new(&path, "write", e.into_error()))?
            }
            None => File::options()
                .write(true)
                .open(&self.tmp_path)
                .map_err(|e| WriteError::new(&path, "reopen temporary file", e))?,
        };
        file.sync_all().map_err(|e| WriteError::new(&path, "fsync", e))?;
        Ok(())
    }

    fn rename(mut self) -> Result<PathBuf, WriteError> {
        let path = self.final_path.clone();
        fs::rename(&self.tmp_path, &path).map_err(|e| WriteError::new(&path, "rename temporary file", e))?;
        self.done = true;
        untrack(&self.tmp_path);
        sync_parent(&path);
        Ok(path)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.done {
            drop(self.out.take());
            let _ = fs::remove_file(&self.tmp_path);
            untrack(&self.tmp_path);
        }
    }
}

/// Write a whole file atomically: `body` writes its content into the buffered temporary.
pub fn write_file(path: &Path, body: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>) -> Result<(), WriteError> {
    let mut f = AtomicFile::create(path)?;
    body(f.out()).map_err(|e| WriteError::new(path, "write", e))?;
    f.commit().map(|_| ())
}

/// [`write_file`] of bytes held in memory.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    write_file(path, |w| w.write_all(bytes))
}

/// A folder that exists only under a hidden temporary name until [`AtomicDir::commit`] renames it into
/// place (replacing an older folder of that name: a reader sees the old one or the new one, never a
/// mix). Files written into it should be synced by their writer ([`sync_file`]). Dropping it without
/// committing removes the temporary folder and everything in it.
pub struct AtomicDir {
    final_path: PathBuf,
    tmp_path: PathBuf,
    done: bool,
}

impl AtomicDir {
    pub fn create(final_path: &Path) -> Result<Self, WriteError> {
        let tmp_path = temp_name(final_path);
        fs::create_dir(&tmp_path).map_err(|e| WriteError::new(final_path, "create temporary folder", e))?;
        track(&tmp_path);
        Ok(AtomicDir {
            final_path: final_path.to_path_buf(),
            tmp_path,
            done: false,
        })
    }

    /// Where to write the folder's files until it is committed.
    pub fn path(&self) -> &Path {
        &self.tmp_path
    }

    pub fn final_path(&self) -> &Path {
        &self.final_path
    }

    pub fn commit(mut self) -> Result<PathBuf, WriteError> {
        let path = self.final_path.clone();
        sync_dir(&self.tmp_path);
        // A folder cannot be renamed over a non-empty one: the old one is first renamed aside (to a
        // temporary name, so a kill between the two renames leaves a leftover the next run removes).
        let old = path.exists().then(|| temp_name(&path));
        if let Some(old) = &old {
            fs::rename(&path, old).map_err(|e| WriteError::new(&path, "move the previous folder aside", e))?;
        }
        if let Err(e) = fs::rename(&self.tmp_path, &path) {
            if let Some(old) = &old {
                let _ = fs::rename(old, &path);
            }
            return Err(WriteError::new(&path, "rename temporary folder", e));
        }
        self.done = true;
        untrack(&self.tmp_path);
        if let Some(old) = &old {
            let _ = fs::remove_dir_all(old);
        }
        sync_parent(&path);
        Ok(path)
    }
}

impl Drop for AtomicDir {
    fn drop(&mut self) {
        if !self.done {
            let _ = fs::remove_dir_all(&self.tmp_path);
            untrack(&self.tmp_path);
        }
    }
}

/// `dir/.NAME.PID.N.tmp`: same directory (the rename stays atomic), hidden, unique per writer. A long
/// NAME is cut (at a character boundary) so the temporary's name stays within [`MAX_NAME_BYTES`]
/// whenever the final name does.
pub fn temp_name(final_path: &Path) -> PathBuf {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let suffix = format!(".{}.{n}.tmp", std::process::id());
    let name = final_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let keep = MAX_NAME_BYTES.saturating_sub(1 + suffix.len());
    final_path.with_file_name(format!(".{}{suffix}", cut(&name, keep)))
}

/// The longest prefix of `s` within `bytes` bytes, ending at a character boundary.
fn cut(s: &str, bytes: usize) -> &str {
    let mut end = bytes.min(s.len());
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    &s[..end]
}

/// Remove the temporaries of `final_path` (files or folders) that a process no longer running left: a
/// run killed with SIGKILL cannot clean up after itself, so the next one writing the same file does.
/// Returns how many were removed. Where liveness cannot be told (no `/proc`), nothing is removed.
pub fn remove_stale_temporaries(final_path: &Path) -> usize {
    let (Some(dir), Some(name)) = (final_path.parent(), final_path.file_name()) else {
        return 0;
    };
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    // The cut matches [`temp_name`]'s longest cut, so a long name's temporaries are found too.
    // A name short enough is never cut: its temporaries are `.NAME.` and more. A longer one's prefix
    // is its shortest cut (the longest PID and counter).
    let name = name.to_string_lossy();
    let never_cut = MAX_NAME_BYTES - 1 - ".4294967295.18446744073709551615.tmp".len();
    let prefix = if name.len() <= never_cut {
        format!(".{name}.")
    } else {
        format!(".{}", cut(&name, never_cut))
    };
    remove_stale(dir, |file| file.starts_with(&prefix))
}

/// [`remove_stale_temporaries`] for every temporary in `dir` (a cache's own folder, as USD value
/// clips have).
pub fn remove_stale_temporaries_in(dir: &Path) -> usize {
    remove_stale(dir, |_| true)
}

/// The PID in a temporary's name `.NAME.PID.N.tmp`, if `file` is one.
pub fn temporary_owner(file: &str) -> Option<u32> {
    if !file.starts_with('.') {
        return None;
    }
    let stem = file.strip_suffix(".tmp")?;
    let mut parts = stem.rsplit('.');
    let (n, pid) = (parts.next()?, parts.next()?);
    n.parse::<u64>().ok()?;
    pid.parse::<u32>().ok()
}

/// Whether a temporary's writer has ended (so the temporary is garbage); `None` where it cannot be told.
pub fn writer_ended(pid: u32) -> Option<bool> {
    if !Path::new("/proc/self").exists() {
        return None;
    }
    Some(pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists())
}

fn remove_stale(dir: &Path, ours: impl Fn(&str) -> bool) -> usize {
    let Ok(rd) = fs::read_dir(dir) else { return 0 };
    let mut removed = 0;
    for e in rd.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = temporary_owner(&file).filter(|_| ours(&file)) else {
            continue;
        };
        if writer_ended(pid) != Some(true) {
            continue;
        }
        let gone = match e.file_type() {
            Ok(t) if t.is_dir() => fs::remove_dir_all(e.path()).is_ok(),
            _ => fs::remove_file(e.path()).is_ok(),
        };
        removed += gone as usize;
    }
    removed
}

/// fsync a file written by other means (into an [`AtomicDir`]).
pub fn sync_file(path: &Path) -> Result<(), WriteError> {
    File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(|e| WriteError::new(path, "fsync", e))
}

/// Make a rename durable. Best effort: some file systems refuse to open directories.
pub fn sync_parent(path: &Path) {
    if let Some(dir) = path.parent() {
        sync_dir(if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        });
    }
}

fn sync_dir(dir: &Path) {
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What a signal's immediate exit would leave: the open temporaries (a file and a folder) are
    /// removed, committed and dropped ones are no longer tracked, final files stay.
    #[test]
    fn live_temporaries_are_removed_on_request() {
        let d = tempfile::tempdir().unwrap();
        let mut open = AtomicFile::create(&d.path().join("open.usdc")).unwrap();
        open.out().write_all(b"half").unwrap();
        let dir = AtomicDir::create(&d.path().join("frames")).unwrap();
        fs::write(dir.path().join("f.0001.obj"), "v 0 0 0").unwrap();
        write_bytes(&d.path().join("done.pc2"), b"whole").unwrap();
        drop(AtomicFile::create(&d.path().join("dropped.glb")).unwrap());
        let before = names(d.path());
        assert_eq!(before.len(), 3, "{before:?}");
        // (Other tests of this binary hold temporaries of their own at the same time.)
        let tracked = || live().iter().filter(|p| p.starts_with(d.path())).count();
        assert_eq!(tracked(), 2, "the committed and the dropped are no longer tracked");
        assert_eq!(remove_live_where(|p| p.starts_with(d.path())), 2);
        assert_eq!(tracked(), 0);
        assert_eq!(names(d.path()), ["done.pc2"]);
        drop((open, dir)); // their drops find nothing left to remove
        assert_eq!(names(d.path()), ["done.pc2"]);
    }

    /// Files committed together land together: when one cannot be synced, none is renamed and the
    /// old files stay; when all can, all are in place and no temporary is left.
    #[test]
    fn files_committed_together_land_together_or_not_at_all() {
        let d = tempfile::tempdir().unwrap();
        let (a, b) = (d.path().join("g.obj"), d.path().join("g.garment.json"));
        fs::write(&a, "old obj").unwrap();
        fs::write(&b, "old mask").unwrap();
        let mut fa = AtomicFile::create(&a).unwrap();
        fa.out().write_all(b"new obj").unwrap();
        // A reserved path nobody wrote: its sync fails (no temporary to reopen).
        let fb = AtomicFile::reserve(&b);
        assert!(AtomicFile::commit_together(vec![fa, fb]).is_err());
        assert_eq!(fs::read_to_string(&a).unwrap(), "old obj");
        assert_eq!(fs::read_to_string(&b).unwrap(), "old mask");
        assert_eq!(names(d.path()), ["g.garment.json", "g.obj"], "no temporary left");
        let mut files = Vec::new();
        for (p, text) in [(&a, "new obj"), (&b, "new mask")] {
            let mut f = AtomicFile::create(p).unwrap();
            f.out().write_all(text.as_bytes()).unwrap();
            files.push(f);
        }
        assert_eq!(AtomicFile::commit_together(files).unwrap(), [a.clone(), b.clone()]);
        assert_eq!(fs::read_to_string(&a).unwrap(), "new obj");
        assert_eq!(fs::read_to_string(&b).unwrap(), "new mask");
        assert_eq!(names(d.path()), ["g.garment.json", "g.obj"]);
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn nothing_under_final_name_until_commit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.bin");
        let mut f = AtomicFile::create(&path).unwrap();
        f.out().write_all(b"hello").unwrap();
        assert!(!path.exists());
        f.commit().unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"hello");
        assert_eq!(names(dir.path()), ["a.bin"], "temporary left behind");
    }

    #[test]
    fn drop_removes_temporary_and_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.bin");
        write_bytes(&path, b"old").unwrap();
        let mut f = AtomicFile::create(&path).unwrap();
        f.out().write_all(b"partial").unwrap();
        drop(f);
        assert_eq!(names(dir.path()), ["b.bin"]);
        assert_eq!(fs::read(&path).unwrap(), b"old");
    }

    #[test]
    fn a_failing_body_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.json");
        let err = write_file(&path, |w| {
            w.write_all(b"{")?;
            Err(io::Error::other("disk full"))
        })
        .unwrap_err();
        assert!(
            err.to_string().contains("c.json") && err.to_string().contains("disk full"),
            "{err}"
        );
        assert!(names(dir.path()).is_empty());
    }

    #[test]
    fn reserved_path_is_committed_after_a_library_writes_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.exr");
        let f = AtomicFile::reserve(&path);
        fs::write(f.tmp_path(), b"xyz").unwrap();
        assert!(!path.exists());
        f.commit().unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"xyz");
        assert_eq!(names(dir.path()), ["d.exr"]);
    }

    #[test]
    fn folder_replaces_the_old_one_whole() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frames");
        fs::create_dir(&path).unwrap();
        fs::write(path.join("old_only.obj"), b"1").unwrap();
        let d = AtomicDir::create(&path).unwrap();
        fs::write(d.path().join("f_0000.obj"), b"2").unwrap();
        assert_eq!(
            names(&path),
            ["old_only.obj"],
            "the new folder showed before its commit"
        );
        d.commit().unwrap();
        assert_eq!(names(&path), ["f_0000.obj"]);
        assert_eq!(names(dir.path()), ["frames"], "temporary or old folder left behind");
        let d = AtomicDir::create(&path).unwrap();
        fs::write(d.path().join("x"), b"3").unwrap();
        drop(d);
        assert_eq!(names(dir.path()), ["frames"]);
        assert_eq!(names(&path), ["f_0000.obj"]);
    }

    #[test]
    fn long_names_keep_temporaries_within_the_file_system_limit() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["a".repeat(MAX_NAME_BYTES), format!("{}.usdc", "é".repeat(120))] {
            let path = dir.path().join(&name);
            let tmp = temp_name(&path);
            let tmp_name = tmp.file_name().unwrap().to_str().unwrap();
            assert!(tmp_name.len() <= MAX_NAME_BYTES, "{} bytes", tmp_name.len());
            assert_eq!(temporary_owner(tmp_name), Some(std::process::id()));
            // The real file system takes it (ext4/tmpfs refuse names over 255 bytes).
            write_bytes(&path, b"ok").unwrap();
            assert_eq!(fs::read(&path).unwrap(), b"ok");
        }
    }

    #[test]
    fn stale_temporaries_of_dead_writers_go_and_live_ones_stay() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e.pc2");
        // PID 4294967 is above Linux's pid_max (4,194,304): surely not running.
        let dead_file = dir.path().join(".e.pc2.4294967.0.tmp");
        let dead_dir = dir.path().join(".e.pc2.4294967.1.tmp");
        let live = dir.path().join(format!(".e.pc2.{}.9.tmp", std::process::id()));
        let other = dir.path().join(".e.pc2x.4294967.0.tmp");
        fs::write(&dead_file, b"x").unwrap();
        fs::create_dir(&dead_dir).unwrap();
        fs::write(dead_dir.join("inside"), b"x").unwrap();
        fs::write(&live, b"x").unwrap();
        fs::write(&other, b"x").unwrap();
        assert_eq!(remove_stale_temporaries(&path), 2);
        assert!(!dead_file.exists() && !dead_dir.exists());
        assert!(live.exists(), "a live writer's temporary was removed");
        assert!(other.exists(), "another file's temporary was removed");
        assert_eq!(remove_stale_temporaries_in(dir.path()), 1);
        assert!(live.exists() && !other.exists());
    }

    #[test]
    fn unwritable_directory_is_an_error_naming_the_file_and_the_reason() {
        let err = AtomicFile::create(Path::new("/nonexistent-dir/x.usdc")).err().unwrap();
        let msg = err.to_string();
        assert!(
            msg.contains("/nonexistent-dir/x.usdc") && msg.contains("No such file"),
            "{msg}"
        );
    }
}
