//! A streaming writer of USD's text format (.usda). Each animated attribute's samples are spooled to
//! their own hidden temporary file as frames arrive (memory stays flat), and `finish` assembles the
//! layer: header, prims, and each attribute's `timeSamples` block copied from its spool.
//!
//! Floats are printed with Rust's shortest round-trip formatting, so usd-core reads back the same f32.

use std::fmt::Write as _;
use std::fs::{self, File};
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use super::layer::{AttrSpec, LayerSpec, PrimSpec, Specifier, Value};
use crate::atomic::{AtomicFile, temp_name};
use crate::cache::error::{CacheError, CacheResult};

struct Spool {
    path: PathBuf,
    out: Option<BufWriter<File>>,
}

impl Drop for Spool {
    fn drop(&mut self) {
        self.out.take();
        let _ = fs::remove_file(&self.path);
    }
}

pub(crate) struct UsdaWriter {
    file: AtomicFile,
    spools: Vec<Spool>,
    line: String,
}

impl UsdaWriter {
    pub(crate) fn create(path: &Path, n_streams: usize) -> CacheResult<Self> {
        let file = AtomicFile::create(path)?;
        let mut spools = Vec::with_capacity(n_streams);
        for _ in 0..n_streams {
            let p = temp_name(path);
            let f = File::create(&p).map_err(|e| CacheError::io(path, "create sample spool", e))?;
            spools.push(Spool {
                path: p,
                out: Some(BufWriter::with_capacity(1 << 18, f)),
            });
        }
        Ok(UsdaWriter {
            file,
            spools,
            line: String::new(),
        })
    }

    pub(crate) fn path(&self) -> &Path {
        self.file.final_path()
    }

    pub(crate) fn sample_vec3f(&mut self, stream: usize, time: f64, values: &[[f32; 3]]) -> CacheResult<()> {
        self.line.clear();
        let _ = write!(self.line, "            {}: ", fmt_f64(time));
        vec3f_list(&mut self.line, values);
        self.line.push_str(",\n");
        let path = self.file.final_path().to_path_buf();
        let out = self.spools[stream].out.as_mut().expect("spool open");
        out.write_all(self.line.as_bytes())
            .map_err(|e| CacheError::io(&path, "write sample spool", e))
    }

    pub(crate) fn finish(mut self, layer: &LayerSpec) -> CacheResult<PathBuf> {
        let path = self.file.final_path().to_path_buf();
        let io = |e| CacheError::io(&path, "write", e);
        let mut head = String::from("#usda 1.0\n(\n");
        for (k, v) in &layer.metadata {
            let _ = writeln!(head, "    {k} = {}", value_text(v, 1));
        }
        head.push_str(")\n");
        self.file.out().write_all(head.as_bytes()).map_err(io)?;
        for p in &layer.prims {
            self.prim(p, 0, true)?;
        }
        Ok(self.file.commit()?)
    }

    fn prim(&mut self, p: &PrimSpec, depth: usize, blank_line: bool) -> CacheResult<()> {
        let path = self.file.final_path().to_path_buf();
        let ind = "    ".repeat(depth);
        let mut s = String::new();
        let spec = match p.specifier {
            Specifier::Def => "def",
            Specifier::Over => "over",
        };
        // A blank line before every prim but the first in its block.
        let gap = if blank_line { "\n" } else { "" };
        let _ = write!(s, "{gap}{ind}{spec} ");
        if let Some(t) = p.type_name {
            let _ = write!(s, "{t} ");
        }
        let _ = write!(s, "\"{}\"", p.name);
        if !p.metadata.is_empty() {
            s.push_str(" (\n");
            for (k, v) in &p.metadata {
                let _ = writeln!(s, "{ind}    {k} = {}", value_text(v, depth + 1));
            }
            let _ = write!(s, "{ind})");
        }
        let _ = writeln!(s, "\n{ind}{{");
        self.file
            .out()
            .write_all(s.as_bytes())
            .map_err(|e| CacheError::io(&path, "write", e))?;
        for a in &p.attrs {
            self.attr(a, depth + 1)?;
        }
        for (i, c) in p.children.iter().enumerate() {
            self.prim(c, depth + 1, i > 0 || !p.attrs.is_empty())?;
        }
        let end = format!("{ind}}}\n");
        self.file
            .out()
            .write_all(end.as_bytes())
            .map_err(|e| CacheError::io(&path, "write", e))
    }

    fn attr(&mut self, a: &AttrSpec, depth: usize) -> CacheResult<()> {
        let path = self.file.final_path().to_path_buf();
        let ind = "    ".repeat(depth);
        let uniform = if a.uniform { "uniform " } else { "" };
        let decl = format!("{ind}{uniform}{} {}", a.type_name, a.name);
        let mut s = decl.clone();
        if let Some(v) = &a.default {
            let _ = write!(s, " = {}", value_text(v, depth + 1));
        }
        if let Some(i) = a.interpolation {
            let _ = write!(s, " (\n{ind}    interpolation = \"{i}\"\n{ind})");
        }
        s.push('\n');
        if a.samples.is_some() {
            let _ = writeln!(s, "{decl}.timeSamples = {{");
        }
        let out = self.file.out();
        out.write_all(s.as_bytes())
            .map_err(|e| CacheError::io(&path, "write", e))?;
        if let Some(k) = a.samples {
            let spool = &mut self.spools[k];
            let f = spool.out.take().expect("spool used once");
            let f = f
                .into_inner()
                .map_err(|e| CacheError::io(&path, "write sample spool", e.into_error()))?;
            drop(f);
            let mut r =
                BufReader::new(File::open(&spool.path).map_err(|e| CacheError::io(&path, "read sample spool", e))?);
            std::io::copy(&mut r, self.file.out()).map_err(|e| CacheError::io(&path, "write", e))?;
            let close = format!("{ind}}}\n");
            self.file
                .out()
                .write_all(close.as_bytes())
                .map_err(|e| CacheError::io(&path, "write", e))?;
        }
        Ok(())
    }
}

fn fmt_f64(v: f64) -> String {
    format!("{v}")
}

fn vec3f_list(s: &mut String, values: &[[f32; 3]]) {
    s.push('[');
    for (i, p) in values.iter().enumerate() {
        if i > 0 {
            s.push_str(", ");
        }
        let _ = write!(s, "({}, {}, {})", p[0], p[1], p[2]);
    }
    s.push(']');
}

fn quoted(s: &str) -> String {
    let mut o = String::with_capacity(s.len() + 2);
    o.push('"');
    for c in s.chars() {
        match c {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            '\n' => o.push_str("\\n"),
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

/// usda type name of a dictionary entry's value.
fn dict_type(v: &Value) -> &'static str {
    match v {
        Value::Token(_) => "token",
        Value::String(_) => "string",
        Value::Double(_) => "double",
        Value::AssetPath(_) => "asset",
        Value::IntArray(_) => "int[]",
        Value::Vec2fArray(_) => "float2[]",
        Value::Vec2dArray(_) => "double2[]",
        Value::AssetPathArray(_) => "asset[]",
        Value::Dictionary(_) => "dictionary",
    }
}

fn value_text(v: &Value, depth: usize) -> String {
    match v {
        Value::Token(t) | Value::String(t) => quoted(t),
        Value::Double(d) => fmt_f64(*d),
        Value::AssetPath(a) => format!("@{a}@"),
        Value::IntArray(a) => {
            let items: Vec<String> = a.iter().map(|i| i.to_string()).collect();
            format!("[{}]", items.join(", "))
        }
        Value::Vec2fArray(a) => {
            let items: Vec<String> = a.iter().map(|p| format!("({}, {})", p[0], p[1])).collect();
            format!("[{}]", items.join(", "))
        }
        Value::Vec2dArray(a) => {
            let items: Vec<String> = a
                .iter()
                .map(|p| format!("({}, {})", fmt_f64(p[0]), fmt_f64(p[1])))
                .collect();
            format!("[{}]", items.join(", "))
        }
        Value::AssetPathArray(a) => {
            let items: Vec<String> = a.iter().map(|p| format!("@{p}@")).collect();
            format!("[{}]", items.join(", "))
        }
        Value::Dictionary(entries) => {
            let ind = "    ".repeat(depth);
            let mut s = String::from("{\n");
            for (k, v) in entries {
                let _ = writeln!(s, "{ind}    {} {k} = {}", dict_type(v), value_text(v, depth + 1));
            }
            let _ = write!(s, "{ind}}}");
            s
        }
    }
}
