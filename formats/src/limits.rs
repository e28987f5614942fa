//! Bounded reads (issue 17 class 5): an input's size is checked from its metadata before a byte is
//! read, and the read stops at the limit whatever the metadata said (a FIFO, a device, a file still
//! growing), so no input makes drape read or hold more than its kind can need. A 1 GB sparse file
//! named `.obj` was read whole before "no triangles"; now it is refused in microseconds.

use std::io::{self, Read};
use std::path::Path;

/// Motion files: the longest AMASS or BVH capture is tens of MB; a glTF with meshes a few hundred.
pub const MOTION_BYTES: u64 = 1 << 30;
/// Meshes (garment OBJs and glTFs, body files): a million-vertex OBJ is about 60 MB.
pub const MESH_BYTES: u64 = 512 << 20;
/// Settings (job files, graph files, garment masks, JSON side files).
pub const SETTINGS_BYTES: u64 = 64 << 20;

/// `n` bytes in the largest unit that keeps it above 1 (`1.0 GiB`).
pub fn human(n: u64) -> String {
    let units = ["bytes", "KiB", "MiB", "GiB", "TiB"];
    let mut v = n as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{n} bytes")
    } else {
        format!("{v:.1} {}", units[u])
    }
}

fn too_large(size: u64, limit: u64, what: &str) -> io::Error {
    io::Error::new(
        io::ErrorKind::FileTooLarge,
        format!("{} is more than the {} a {what} may be", human(size), human(limit)),
    )
}

/// The whole file, at most `limit` bytes of it; `what` names the kind in the error ("motion file").
pub fn read_limited(path: &Path, what: &str, limit: u64) -> io::Result<Vec<u8>> {
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if meta.is_dir() {
        return Err(io::Error::new(io::ErrorKind::IsADirectory, "is a folder, not a file"));
    }
    if meta.len() > limit {
        return Err(too_large(meta.len(), limit, what));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(too_large(bytes.len() as u64, limit, what));
    }
    Ok(bytes)
}

/// [`read_limited`] as UTF-8 text.
pub fn read_text_limited(path: &Path, what: &str, limit: u64) -> io::Result<String> {
    String::from_utf8(read_limited(path, what, limit)?)
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, format!("not UTF-8 text: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_checked_before_reading_and_while_reading() {
        let d = tempfile::tempdir().unwrap();
        let big = d.path().join("big.obj");
        // A sparse file: 2 GiB on paper, nothing on disk.
        std::fs::File::create(&big).unwrap().set_len(2 << 30).unwrap();
        // The whole size in the message: the metadata refused it (a read would stop at the limit).
        let e = read_limited(&big, "garment OBJ", MESH_BYTES).unwrap_err();
        assert_eq!(e.to_string(), "2.0 GiB is more than the 512.0 MiB a garment OBJ may be");
        let small = d.path().join("a.txt");
        std::fs::write(&small, "hello").unwrap();
        assert_eq!(read_text_limited(&small, "x", 5).unwrap(), "hello");
        assert!(read_limited(&small, "x", 4).is_err(), "one byte over");
        assert!(
            read_limited(d.path(), "x", 4)
                .unwrap_err()
                .to_string()
                .contains("folder")
        );
        // A device that never ends stops at the limit.
        let e = read_limited(Path::new("/dev/zero"), "motion file", 1 << 20).unwrap_err();
        assert!(e.to_string().contains("more than the 1.0 MiB"), "{e}");
    }
}
