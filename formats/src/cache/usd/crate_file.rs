//! A streaming writer of USD's binary "crate" format (.usdc), version 0.8.0 (usd-core's default for new
//! files), written from the format as OpenUSD's `crateFile.cpp` reads it (no code taken from it).
//!
//! Layout: an 88-byte bootstrap (`PXR-USDC`, version, offset of the table of contents), then value data
//! in any order, then six structural sections (TOKENS, STRINGS, FIELDS, FIELDSETS, PATHS, SPECS) and the
//! table of contents. Values are referenced by 64-bit `ValueRep`s: bit 63 array, 62 inlined, 61
//! compressed, bits 48..56 the type enum, low 48 bits the payload (a file offset or an inlined value).
//!
//! Streaming: every time sample is written to the file as it arrives and only its 8-byte rep is kept, so
//! memory per animated attribute is 16 bytes per frame (time + rep); value clips bound even that.

use std::collections::HashMap;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::intcode::{compress_i32, fast_compress};
use super::layer::{AttrSpec, LayerSpec, PrimSpec, Specifier, Value};
use crate::atomic::AtomicFile;
use crate::cache::error::{CacheError, CacheResult};

const BOOTSTRAP_BYTES: usize = 88;
const VERSION: [u8; 3] = [0, 8, 0];
/// Int arrays shorter than this are stored raw (the reference reader expects exactly this threshold).
const MIN_COMPRESSED_ARRAY: usize = 16;

// Sdf crate type enum values (crateDataTypes.h).
mod ty {
    pub const INT: u8 = 3;
    pub const DOUBLE: u8 = 9;
    pub const STRING: u8 = 10;
    pub const TOKEN: u8 = 11;
    pub const ASSET_PATH: u8 = 12;
    pub const VEC2D: u8 = 19;
    pub const VEC2F: u8 = 20;
    pub const VEC3F: u8 = 24;
    pub const DICTIONARY: u8 = 31;
    pub const TOKEN_VECTOR: u8 = 41;
    pub const SPECIFIER: u8 = 42;
    pub const VARIABILITY: u8 = 44;
    pub const TIME_SAMPLES: u8 = 46;
    pub const DOUBLE_VECTOR: u8 = 48;
}

// SdfSpecType values.
const SPEC_ATTRIBUTE: u32 = 1;
const SPEC_PRIM: u32 = 6;
const SPEC_PSEUDO_ROOT: u32 = 7;

fn rep(ty: u8, inlined: bool, array: bool, compressed: bool, payload: u64) -> u64 {
    debug_assert!(payload < 1 << 48);
    ((array as u64) << 63) | ((inlined as u64) << 62) | ((compressed as u64) << 61) | ((ty as u64) << 48) | payload
}

/// A node of the path tree, in the depth-first order the PATHS section encodes.
struct PathNode {
    path_index: u32,
    token: u32,
    is_property: bool,
    children: Vec<PathNode>,
}

/// One crate file being written under a temporary name.
pub(crate) struct CrateWriter {
    file: AtomicFile,
    pos: u64,
    tokens: Vec<String>,
    token_ix: HashMap<String, u32>,
    strings: Vec<u32>,
    string_ix: HashMap<String, u32>,
    /// Per animated attribute: (time code, rep of its Vec3f array).
    streams: Vec<Vec<(f64, u64)>>,
    times_dedup: HashMap<Vec<u64>, u64>,
    // Spec table being built at finish.
    fields: Vec<(u32, u64)>,
    field_ix: HashMap<(u32, u64), u32>,
    fieldsets: Vec<u32>,
    specs: Vec<(u32, u32, u32)>,
}

impl CrateWriter {
    pub(crate) fn create(path: &Path, n_streams: usize) -> CacheResult<Self> {
        let mut file = AtomicFile::create(path)?;
        file.out()
            .write_all(&[0u8; BOOTSTRAP_BYTES])
            .map_err(|e| CacheError::io(path, "write", e))?;
        let mut w = CrateWriter {
            file,
            pos: BOOTSTRAP_BYTES as u64,
            tokens: Vec::new(),
            token_ix: HashMap::new(),
            strings: Vec::new(),
            string_ix: HashMap::new(),
            streams: vec![Vec::new(); n_streams],
            times_dedup: HashMap::new(),
            fields: Vec::new(),
            field_ix: HashMap::new(),
            fieldsets: Vec::new(),
            specs: Vec::new(),
        };
        // Token 0 is the empty token: the root path's element, and never a property name (property
        // elements are stored negated, so index 0 could not be told apart).
        w.token("");
        Ok(w)
    }

    pub(crate) fn path(&self) -> &Path {
        self.file.final_path()
    }

    fn io(&self, e: std::io::Error) -> CacheError {
        CacheError::io(self.file.final_path(), "write", e)
    }

    fn write(&mut self, bytes: &[u8]) -> CacheResult<()> {
        self.file
            .out()
            .write_all(bytes)
            .map_err(|e| CacheError::io(self.file.final_path(), "write", e))?;
        self.pos += bytes.len() as u64;
        Ok(())
    }

    fn u64(&mut self, v: u64) -> CacheResult<()> {
        self.write(&v.to_le_bytes())
    }

    fn align8(&mut self) -> CacheResult<()> {
        let pad = (8 - (self.pos % 8) as usize) % 8;
        self.write(&[0u8; 8][..pad])
    }

    fn token(&mut self, s: &str) -> u32 {
        if let Some(&i) = self.token_ix.get(s) {
            return i;
        }
        let i = self.tokens.len() as u32;
        self.tokens.push(s.to_owned());
        self.token_ix.insert(s.to_owned(), i);
        i
    }

    /// Strings live in the token table; the STRINGS section maps string index -> token index.
    fn string(&mut self, s: &str) -> u32 {
        if let Some(&i) = self.string_ix.get(s) {
            return i;
        }
        let t = self.token(s);
        let i = self.strings.len() as u32;
        self.strings.push(t);
        self.string_ix.insert(s.to_owned(), i);
        i
    }

    /// Writes `[n][3]` f32 values as one array value and returns its rep.
    fn vec3f_array(&mut self, values: &[[f32; 3]]) -> CacheResult<u64> {
        self.align8()?;
        let at = self.pos;
        self.u64(values.len() as u64)?;
        self.write(bytemuck::cast_slice(values))?;
        Ok(rep(ty::VEC3F, false, true, false, at))
    }

    /// Appends one time sample of a `[n][3]` f32 array attribute (points, normals, extent, velocities).
    pub(crate) fn sample_vec3f(&mut self, stream: usize, time: f64, values: &[[f32; 3]]) -> CacheResult<()> {
        let r = self.vec3f_array(values)?;
        self.streams[stream].push((time, r));
        Ok(())
    }

    fn pack(&mut self, v: &Value) -> CacheResult<u64> {
        Ok(match v {
            Value::Token(s) => rep(ty::TOKEN, true, false, false, self.token(s) as u64),
            Value::String(s) => rep(ty::STRING, true, false, false, self.string(s) as u64),
            Value::AssetPath(s) => rep(ty::ASSET_PATH, true, false, false, self.token(s) as u64),
            Value::Double(d) => {
                // Doubles exactly representable as f32 are inlined as f32 bits, as usd-core does.
                let f = *d as f32;
                if f as f64 == *d {
                    rep(ty::DOUBLE, true, false, false, f.to_bits() as u64)
                } else {
                    let at = self.pos;
                    self.write(&d.to_le_bytes())?;
                    rep(ty::DOUBLE, false, false, false, at)
                }
            }
            Value::IntArray(a) => {
                self.align8()?;
                let at = self.pos;
                self.u64(a.len() as u64)?;
                if a.len() < MIN_COMPRESSED_ARRAY {
                    self.write(bytemuck::cast_slice(a))?;
                    rep(ty::INT, false, true, false, at)
                } else {
                    let c = compress_i32(a);
                    self.u64(c.len() as u64)?;
                    self.write(&c)?;
                    rep(ty::INT, false, true, true, at)
                }
            }
            Value::Vec2fArray(a) => {
                self.align8()?;
                let at = self.pos;
                self.u64(a.len() as u64)?;
                self.write(bytemuck::cast_slice(a))?;
                rep(ty::VEC2F, false, true, false, at)
            }
            Value::Vec2dArray(a) => {
                self.align8()?;
                let at = self.pos;
                self.u64(a.len() as u64)?;
                self.write(bytemuck::cast_slice(a))?;
                rep(ty::VEC2D, false, true, false, at)
            }
            Value::AssetPathArray(a) => {
                // Array elements are written as string indices (scalar asset paths inline a token index).
                let ix: Vec<u32> = a.iter().map(|s| self.string(s)).collect();
                self.align8()?;
                let at = self.pos;
                self.u64(ix.len() as u64)?;
                self.write(bytemuck::cast_slice(&ix))?;
                rep(ty::ASSET_PATH, false, true, false, at)
            }
            Value::Dictionary(entries) => {
                // Nested values first, then the map: u64 count, per entry a string index, a forward offset
                // (8: the rep follows) and the value's rep.
                let mut packed = Vec::with_capacity(entries.len());
                for (k, v) in entries {
                    let r = self.pack(v)?;
                    packed.push((self.string(k), r));
                }
                let at = self.pos;
                self.u64(packed.len() as u64)?;
                for (k, r) in packed {
                    self.write(&k.to_le_bytes())?;
                    self.u64(8)?;
                    self.u64(r)?;
                }
                rep(ty::DICTIONARY, false, false, false, at)
            }
        })
    }

    fn token_vector(&mut self, names: &[&str]) -> CacheResult<u64> {
        let ix: Vec<u32> = names.iter().map(|s| self.token(s)).collect();
        let at = self.pos;
        self.u64(ix.len() as u64)?;
        self.write(bytemuck::cast_slice(&ix))?;
        Ok(rep(ty::TOKEN_VECTOR, false, false, false, at))
    }

    fn time_samples(&mut self, stream: usize) -> CacheResult<u64> {
        let samples = std::mem::take(&mut self.streams[stream]);
        let key: Vec<u64> = samples.iter().map(|s| s.0.to_bits()).collect();
        let times_rep = match self.times_dedup.get(&key) {
            Some(&r) => r,
            None => {
                let at = self.pos;
                self.u64(samples.len() as u64)?;
                for (t, _) in &samples {
                    self.write(&t.to_le_bytes())?;
                }
                let r = rep(ty::DOUBLE_VECTOR, false, false, false, at);
                self.times_dedup.insert(key, r);
                r
            }
        };
        // [i64 +8][times rep][i64 +8][u64 n][n reps]: the reader follows each forward offset.
        let at = self.pos;
        self.u64(8)?;
        self.u64(times_rep)?;
        self.u64(8)?;
        self.u64(samples.len() as u64)?;
        for (_, r) in &samples {
            self.u64(*r)?;
        }
        Ok(rep(ty::TIME_SAMPLES, false, false, false, at))
    }

    fn field(&mut self, name: &str, r: u64) -> u32 {
        let key = (self.token(name), r);
        if let Some(&i) = self.field_ix.get(&key) {
            return i;
        }
        let i = self.fields.len() as u32;
        self.fields.push(key);
        self.field_ix.insert(key, i);
        i
    }

    fn add_spec(&mut self, path_index: u32, spec_type: u32, fields: Vec<u32>) {
        let set = self.fieldsets.len() as u32;
        self.fieldsets.extend(fields);
        self.fieldsets.push(u32::MAX); // run terminator (a default FieldIndex)
        self.specs.push((path_index, set, spec_type));
    }

    fn next_path(&self) -> u32 {
        self.specs.len() as u32
    }

    fn prim(&mut self, p: &PrimSpec) -> CacheResult<PathNode> {
        let path_index = self.next_path();
        let mut fields = Vec::new();
        let spec = match p.specifier {
            Specifier::Def => 0,
            Specifier::Over => 1,
        };
        let f = self.field("specifier", rep(ty::SPECIFIER, true, false, false, spec));
        fields.push(f);
        if let Some(t) = p.type_name {
            let r = self.pack(&Value::Token(t.into()))?;
            fields.push(self.field("typeName", r));
        }
        for (k, v) in &p.metadata {
            let r = self.pack(v)?;
            fields.push(self.field(k, r));
        }
        if !p.children.is_empty() {
            let names: Vec<&str> = p.children.iter().map(|c| c.name.as_str()).collect();
            let r = self.token_vector(&names)?;
            fields.push(self.field("primChildren", r));
        }
        if !p.attrs.is_empty() {
            let names: Vec<&str> = p.attrs.iter().map(|a| a.name.as_str()).collect();
            let r = self.token_vector(&names)?;
            fields.push(self.field("properties", r));
        }
        self.add_spec(path_index, SPEC_PRIM, fields);
        let token = self.token(&p.name);
        let mut node = PathNode {
            path_index,
            token,
            is_property: false,
            children: Vec::new(),
        };
        for a in &p.attrs {
            node.children.push(self.attr(a)?);
        }
        for c in &p.children {
            node.children.push(self.prim(c)?);
        }
        Ok(node)
    }

    fn attr(&mut self, a: &AttrSpec) -> CacheResult<PathNode> {
        let path_index = self.next_path();
        let mut fields = Vec::new();
        let r = self.pack(&Value::Token(a.type_name.into()))?;
        fields.push(self.field("typeName", r));
        if a.uniform {
            fields.push(self.field("variability", rep(ty::VARIABILITY, true, false, false, 1)));
        }
        if let Some(i) = a.interpolation {
            let r = self.pack(&Value::Token(i.into()))?;
            fields.push(self.field("interpolation", r));
        }
        if let Some(v) = &a.default {
            let r = self.pack(v)?;
            fields.push(self.field("default", r));
        }
        if let Some(s) = a.samples {
            let r = self.time_samples(s)?;
            fields.push(self.field("timeSamples", r));
        }
        self.add_spec(path_index, SPEC_ATTRIBUTE, fields);
        let token = self.token(&a.name);
        Ok(PathNode {
            path_index,
            token,
            is_property: true,
            children: Vec::new(),
        })
    }

    /// Writes the layer's specs, the structural sections and the bootstrap; renames onto the final name.
    pub(crate) fn finish(mut self, layer: &LayerSpec) -> CacheResult<PathBuf> {
        // Pseudo-root: layer metadata and the root prims.
        let mut fields = Vec::new();
        for (k, v) in &layer.metadata {
            let r = self.pack(v)?;
            fields.push(self.field(k, r));
        }
        let names: Vec<&str> = layer.prims.iter().map(|c| c.name.as_str()).collect();
        if !names.is_empty() {
            let r = self.token_vector(&names)?;
            fields.push(self.field("primChildren", r));
        }
        self.add_spec(0, SPEC_PSEUDO_ROOT, fields);
        let mut root = PathNode {
            path_index: 0,
            token: 0,
            is_property: false,
            children: Vec::new(),
        };
        for p in &layer.prims {
            root.children.push(self.prim(p)?);
        }

        let mut toc: Vec<(&'static str, u64, u64)> = Vec::new();
        let mut section = |w: &mut Self, name: &'static str, body: Vec<u8>| -> CacheResult<()> {
            let start = w.pos;
            w.write(&body)?;
            toc.push((name, start, body.len() as u64));
            Ok(())
        };
        let b = self.tokens_section();
        section(&mut self, "TOKENS", b)?;
        let b = self.strings_section();
        section(&mut self, "STRINGS", b)?;
        let b = self.fields_section();
        section(&mut self, "FIELDS", b)?;
        let b = self.fieldsets_section();
        section(&mut self, "FIELDSETS", b)?;
        let b = paths_section(&root, self.specs.len());
        section(&mut self, "PATHS", b)?;
        let b = self.specs_section();
        section(&mut self, "SPECS", b)?;

        let toc_offset = self.pos;
        self.u64(toc.len() as u64)?;
        for (name, start, size) in &toc {
            let mut n = [0u8; 16];
            n[..name.len()].copy_from_slice(name.as_bytes());
            self.write(&n)?;
            self.u64(*start)?;
            self.u64(*size)?;
        }
        let mut boot = [0u8; BOOTSTRAP_BYTES];
        boot[..8].copy_from_slice(b"PXR-USDC");
        boot[8..11].copy_from_slice(&VERSION);
        boot[16..24].copy_from_slice(&toc_offset.to_le_bytes());
        let out = self.file.out();
        out.seek(SeekFrom::Start(0))
            .map_err(|e| CacheError::io(self.file.final_path(), "seek", e))?;
        self.file.out().write_all(&boot).map_err(|e| self.io(e))?;
        Ok(self.file.commit()?)
    }

    fn tokens_section(&self) -> Vec<u8> {
        let mut chars = Vec::new();
        for t in &self.tokens {
            chars.extend_from_slice(t.as_bytes());
            chars.push(0);
        }
        let c = fast_compress(&chars);
        let mut b = Vec::with_capacity(24 + c.len());
        b.extend_from_slice(&(self.tokens.len() as u64).to_le_bytes());
        b.extend_from_slice(&(chars.len() as u64).to_le_bytes());
        b.extend_from_slice(&(c.len() as u64).to_le_bytes());
        b.extend_from_slice(&c);
        b
    }

    fn strings_section(&self) -> Vec<u8> {
        let mut b = (self.strings.len() as u64).to_le_bytes().to_vec();
        b.extend_from_slice(bytemuck::cast_slice(&self.strings));
        b
    }

    fn fields_section(&self) -> Vec<u8> {
        let mut b = (self.fields.len() as u64).to_le_bytes().to_vec();
        let toks: Vec<i32> = self.fields.iter().map(|f| f.0 as i32).collect();
        push_compressed(&mut b, &toks);
        let reps: Vec<u64> = self.fields.iter().map(|f| f.1).collect();
        let c = fast_compress(bytemuck::cast_slice(&reps));
        b.extend_from_slice(&(c.len() as u64).to_le_bytes());
        b.extend_from_slice(&c);
        b
    }

    fn fieldsets_section(&self) -> Vec<u8> {
        let mut b = (self.fieldsets.len() as u64).to_le_bytes().to_vec();
        let v: Vec<i32> = self.fieldsets.iter().map(|&f| f as i32).collect();
        push_compressed(&mut b, &v);
        b
    }

    fn specs_section(&self) -> Vec<u8> {
        let mut b = (self.specs.len() as u64).to_le_bytes().to_vec();
        let col = |k: usize| -> Vec<i32> { self.specs.iter().map(|s| [s.0, s.1, s.2][k] as i32).collect() };
        for k in 0..3 {
            push_compressed(&mut b, &col(k));
        }
        b
    }
}

fn push_compressed(b: &mut Vec<u8>, v: &[i32]) {
    let c = compress_i32(v);
    b.extend_from_slice(&(c.len() as u64).to_le_bytes());
    b.extend_from_slice(&c);
}

/// PATHS: u64 path count, u64 encoded count, then compressed path indices, element tokens (negative for
/// properties) and jumps (-1 child only, 0 sibling only, -2 leaf, > 0 both: offset to the sibling).
fn paths_section(root: &PathNode, n_paths: usize) -> Vec<u8> {
    let (mut ix, mut tok, mut jump) = (Vec::new(), Vec::new(), Vec::new());
    fn walk(n: &PathNode, has_sibling: bool, ix: &mut Vec<i32>, tok: &mut Vec<i32>, jump: &mut Vec<i32>) {
        let me = ix.len();
        ix.push(n.path_index as i32);
        tok.push(if n.is_property {
            -(n.token as i32)
        } else {
            n.token as i32
        });
        jump.push(0);
        let last = n.children.len().saturating_sub(1);
        for (i, c) in n.children.iter().enumerate() {
            walk(c, i != last, ix, tok, jump);
        }
        jump[me] = match (n.children.is_empty(), has_sibling) {
            (false, true) => (ix.len() - me) as i32,
            (true, true) => 0,
            (false, false) => -1,
            (true, false) => -2,
        };
    }
    walk(root, false, &mut ix, &mut tok, &mut jump);
    debug_assert_eq!(ix.len(), n_paths);
    let mut b = (n_paths as u64).to_le_bytes().to_vec();
    b.extend_from_slice(&(ix.len() as u64).to_le_bytes());
    push_compressed(&mut b, &ix);
    push_compressed(&mut b, &tok);
    push_compressed(&mut b, &jump);
    b
}

#[cfg(test)]
mod tests {
    use super::super::intcode::{decode_i32, fast_decompress};
    use super::*;

    fn node(path_index: u32, token: u32, is_property: bool, children: Vec<PathNode>) -> PathNode {
        PathNode {
            path_index,
            token,
            is_property,
            children,
        }
    }

    /// Reads one `u64 size + compressed ints` block.
    fn ints(b: &[u8], at: &mut usize, n: usize) -> Vec<i32> {
        let len = u64::from_le_bytes(b[*at..*at + 8].try_into().unwrap()) as usize;
        *at += 8;
        let raw = fast_decompress(&b[*at..*at + len], 4 + (n * 2).div_ceil(8) + 4 * n);
        *at += len;
        decode_i32(&raw, n)
    }

    #[test]
    fn path_jumps_follow_the_readers_rules() {
        // / -> { /A -> { /A.x, /A/B }, /C }, in depth-first order with jumps as the reader expects:
        // -1 child only, 0 sibling only, -2 leaf, > 0 child and sibling (offset to the sibling).
        let root = node(
            0,
            0,
            false,
            vec![
                node(1, 5, false, vec![node(2, 6, true, vec![]), node(3, 7, false, vec![])]),
                node(4, 8, false, vec![]),
            ],
        );
        let b = paths_section(&root, 5);
        assert_eq!(u64::from_le_bytes(b[0..8].try_into().unwrap()), 5);
        assert_eq!(u64::from_le_bytes(b[8..16].try_into().unwrap()), 5);
        let mut at = 16;
        assert_eq!(ints(&b, &mut at, 5), [0, 1, 2, 3, 4]);
        assert_eq!(ints(&b, &mut at, 5), [0, 5, -6, 7, 8]);
        // /A's sibling /C is at index 1 + 3.
        assert_eq!(ints(&b, &mut at, 5), [-1, 3, 0, -2, -2]);
        assert_eq!(at, b.len());
    }

    #[test]
    fn reps_pack_type_flags_and_payload() {
        let r = rep(ty::VEC3F, false, true, false, 0x1234);
        assert_eq!(r >> 63, 1);
        assert_eq!((r >> 48) & 0xFF, 24);
        assert_eq!(r & ((1 << 48) - 1), 0x1234);
        let r = rep(ty::TOKEN, true, false, false, 7);
        assert_eq!((r >> 62) & 3, 1);
    }
}
