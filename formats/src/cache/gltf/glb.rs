//! The binary side of a GLB being written: one buffer spooled to a hidden temporary file as data
//! arrives (memory stays flat), buffer views and accessors collected as JSON, and the final container
//! (12-byte header, JSON chunk, BIN chunk) assembled under a temporary name and renamed.

use std::fs::{self, File};
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::atomic::{AtomicFile, temp_name};
use crate::cache::error::{CacheError, CacheResult};

pub(crate) const FLOAT: u32 = 5126;
pub(crate) const UNSIGNED_INT: u32 = 5125;
pub(crate) const UNSIGNED_SHORT: u32 = 5123;
pub(crate) const ARRAY_BUFFER: u32 = 34962;
pub(crate) const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// glTF's 4-byte alignment of every buffer view (all our components are 2 or 4 bytes).
const ALIGN: u64 = 4;

pub(crate) struct BinSpool {
    final_path: PathBuf,
    tmp: PathBuf,
    out: Option<BufWriter<File>>,
    len: u64,
    pub(crate) views: Vec<Value>,
    pub(crate) accessors: Vec<Value>,
}

impl BinSpool {
    pub(crate) fn create(final_path: &Path) -> CacheResult<Self> {
        let tmp = temp_name(final_path);
        let f = File::create(&tmp).map_err(|e| CacheError::io(final_path, "create buffer spool", e))?;
        Ok(BinSpool {
            final_path: final_path.into(),
            tmp,
            out: Some(BufWriter::with_capacity(1 << 20, f)),
            len: 0,
            views: Vec::new(),
            accessors: Vec::new(),
        })
    }

    fn io(&self, e: std::io::Error) -> CacheError {
        CacheError::io(&self.final_path, "write buffer spool", e)
    }

    /// Appends `bytes` as a new buffer view; returns its index.
    pub(crate) fn view(&mut self, bytes: &[u8], target: Option<u32>) -> CacheResult<usize> {
        let pad = ((ALIGN - self.len % ALIGN) % ALIGN) as usize;
        let out = self.out.as_mut().expect("spool open");
        let r = out.write_all(&[0u8; 4][..pad]).and_then(|_| out.write_all(bytes));
        r.map_err(|e| self.io(e))?;
        self.len += pad as u64;
        let mut v = json!({"buffer": 0, "byteOffset": self.len, "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.len += bytes.len() as u64;
        self.views.push(v);
        Ok(self.views.len() - 1)
    }

    pub(crate) fn accessor(&mut self, a: Value) -> usize {
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    /// Dense accessor over a new view of `[n][K]` f32 values.
    pub(crate) fn floats<const K: usize>(
        &mut self,
        values: &[[f32; K]],
        ty: &str,
        target: Option<u32>,
        bounds: bool,
    ) -> CacheResult<usize> {
        let view = self.view(bytemuck::cast_slice(values.as_flattened()), target)?;
        let mut a = json!({"bufferView": view, "componentType": FLOAT, "count": values.len(), "type": ty});
        if bounds {
            let (lo, hi) = min_max(values);
            a["min"] = json!(lo);
            a["max"] = json!(hi);
        }
        Ok(self.accessor(a))
    }

    /// Writes the GLB: `json` gets the buffer, views and accessors; returns the final path.
    pub(crate) fn finish(mut self, mut doc: Value) -> CacheResult<PathBuf> {
        let path = self.final_path.clone();
        let out = self.out.take().expect("spool open");
        out.into_inner()
            .map_err(|e| CacheError::io(&path, "write buffer spool", e.into_error()))?;
        doc["buffers"] = json!([{"byteLength": self.len}]);
        doc["bufferViews"] = Value::Array(std::mem::take(&mut self.views));
        doc["accessors"] = Value::Array(std::mem::take(&mut self.accessors));
        let mut js = serde_json::to_vec(&doc).expect("json");
        js.resize(js.len().next_multiple_of(4), b' ');
        let bin_len = self.len.next_multiple_of(4);
        let total = 12 + 8 + js.len() as u64 + 8 + bin_len;
        if total > u32::MAX as u64 {
            return Err(CacheError::invalid(
                &path,
                "length",
                format!("GLB would be {total} bytes, over 4 GiB"),
            ));
        }
        let mut file = AtomicFile::create(&path)?;
        let io = |e| CacheError::io(&path, "write", e);
        let o = file.out();
        o.write_all(b"glTF").map_err(io)?;
        o.write_all(&2u32.to_le_bytes()).map_err(io)?;
        o.write_all(&(total as u32).to_le_bytes()).map_err(io)?;
        o.write_all(&(js.len() as u32).to_le_bytes()).map_err(io)?;
        o.write_all(b"JSON").map_err(io)?;
        o.write_all(&js).map_err(io)?;
        o.write_all(&(bin_len as u32).to_le_bytes()).map_err(io)?;
        o.write_all(b"BIN\0").map_err(io)?;
        let mut r = BufReader::new(File::open(&self.tmp).map_err(|e| CacheError::io(&path, "read buffer spool", e))?);
        let copied = std::io::copy(&mut r, o).map_err(io)?;
        debug_assert_eq!(copied, self.len);
        o.write_all(&[0u8; 4][..(bin_len - self.len) as usize]).map_err(io)?;
        Ok(file.commit()?)
    }
}

impl Drop for BinSpool {
    fn drop(&mut self) {
        self.out.take();
        let _ = fs::remove_file(&self.tmp);
    }
}

/// Component-wise min and max of `[n][k]` values (n >= 1), as glTF's accessor bounds.
pub(crate) fn min_max<const K: usize>(values: &[[f32; K]]) -> (Vec<f32>, Vec<f32>) {
    let mut lo = vec![f32::INFINITY; K];
    let mut hi = vec![f32::NEG_INFINITY; K];
    for v in values {
        for k in 0..K {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    (lo, hi)
}
