//! numpy's `.npz` (a zip of `.npy` arrays) on zip's deflate-only build.
//!
//! Why not npyz's own `npz` feature: it depends on zip with its default features (bzip2, zstd built
//! from C, AES), about 70 unit-seconds of a cold build on 2 cores (notes/build-cost.md) for
//! compressions numpy never writes: `np.savez` stores, `np.savez_compressed` deflates.

use std::io::{self, Read, Seek, Write};

use npyz::{AutoSerialize, NpyFile, Serialize, WriteOptions, WriterBuilder};
use zip::result::ZipError;

/// The zip entry of array `name`.
fn entry(name: &str) -> String {
    format!("{name}.npy")
}

/// An `.npz` archive being read.
pub struct NpzArchive<R: Read + Seek> {
    zip: zip::ZipArchive<R>,
}

impl<R: Read + Seek> NpzArchive<R> {
    pub fn new(reader: R) -> io::Result<Self> {
        let zip = zip::ZipArchive::new(reader).map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))?;
        Ok(NpzArchive { zip })
    }

    /// The names of the arrays (entries ending in `.npy`, without it).
    pub fn array_names(&self) -> impl Iterator<Item = &str> {
        self.zip.file_names().filter_map(|f| f.strip_suffix(".npy"))
    }

    /// The array `name`, or `None` when the archive has no such entry.
    pub fn by_name(&mut self, name: &str) -> io::Result<Option<NpyFile<zip::read::ZipFile<'_>>>> {
        match self.zip.by_name(&entry(name)) {
            Ok(file) => NpyFile::new(file).map(Some),
            Err(ZipError::FileNotFound) => Ok(None),
            Err(ZipError::Io(e)) => Err(e),
            Err(e) => Err(io::Error::new(io::ErrorKind::InvalidData, e)),
        }
    }
}

/// An `.npz` archive being written (each array deflated, as `np.savez_compressed` does).
pub struct NpzWriter<W: Write + Seek> {
    zip: zip::ZipWriter<W>,
}

impl<W: Write + Seek> NpzWriter<W> {
    pub fn new(writer: W) -> Self {
        NpzWriter {
            zip: zip::ZipWriter::new(writer),
        }
    }

    /// Writes array `name` of `shape` (row-major values; `&[]` for a 0-d array) in numpy's dtype
    /// for `T` (`<f8` for f64, ...).
    pub fn array<T: AutoSerialize>(&mut self, name: &str, shape: &[u64], values: &[T]) -> io::Result<()> {
        let mut w = self.start::<T>(name)?.default_dtype().shape(shape).begin_nd()?;
        values.iter().try_for_each(|v| w.push(v))?;
        w.finish()
    }

    /// Writes a unicode string array (`<U{longest}`, as numpy stores `np.array("male")`).
    pub fn strings(&mut self, name: &str, shape: &[u64], values: &[&str]) -> io::Result<()> {
        let longest = values.iter().map(|s| s.chars().count()).max().unwrap_or(1).max(1);
        let dtype = npyz::DType::Plain(
            format!("<U{longest}")
                .parse()
                .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, format!("{e}")))?,
        );
        let mut w = self.start::<str>(name)?.dtype(dtype).shape(shape).begin_nd()?;
        values.iter().try_for_each(|v| w.push(*v))?;
        w.finish()
    }

    fn start<T: Serialize + ?Sized>(
        &mut self,
        name: &str,
    ) -> io::Result<npyz::write_options::WithWriter<&mut zip::ZipWriter<W>, WriteOptions<T>>> {
        let options = zip::write::FileOptions::default().compression_method(zip::CompressionMethod::Deflated);
        self.zip.start_file(entry(name), options)?;
        Ok(WriteOptions::<T>::new().writer(&mut self.zip))
    }

    /// Writes the zip's central directory; the archive is complete after this.
    pub fn finish(mut self) -> io::Result<W> {
        self.zip.finish().map_err(io::Error::other)
    }
}
