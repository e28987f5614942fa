//! A minimal MATLAB level-5 `.mat` reader: numeric arrays, char arrays, structs and cells, plain or
//! zlib-compressed (`miCOMPRESSED`), little-endian. Enough for CLOTH3D's `info.mat`; everything is
//! bounds-checked, since a truncated file must be an error, not a panic.

use std::collections::BTreeMap;
use std::io::Read;

/// A decoded MATLAB value.
#[derive(Clone, Debug, PartialEq)]
pub enum MatValue {
    /// Real numeric data as f64 in column-major order, with its dimensions.
    Numeric {
        dims: Vec<usize>,
        data: Vec<f64>,
    },
    Char(String),
    Struct(BTreeMap<String, MatValue>),
    Cell(Vec<MatValue>),
    /// A class this reader skips (sparse, function handles, objects).
    Unsupported(u8),
}

impl MatValue {
    pub fn field(&self, name: &str) -> Option<&MatValue> {
        match self {
            MatValue::Struct(m) => m.get(name),
            _ => None,
        }
    }
}

const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;
const MI_UTF8: u32 = 16;

struct Cursor<'a> {
    b: &'a [u8],
    i: usize,
}

type R<T> = Result<T, String>;

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> R<&'a [u8]> {
        let end = self
            .i
            .checked_add(n)
            .filter(|e| *e <= self.b.len())
            .ok_or("truncated data element")?;
        let s = &self.b[self.i..end];
        self.i = end;
        Ok(s)
    }
    fn u32(&mut self) -> R<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    /// A data element tag: (type, payload). Handles the small-element form (payload ≤ 4 bytes packed
    /// into the tag) and pads to 8 bytes.
    fn element(&mut self) -> R<(u32, &'a [u8])> {
        let first = self.u32()?;
        if first >> 16 != 0 {
            let (ty, n) = (first & 0xffff, (first >> 16) as usize);
            if n > 4 {
                return Err("bad small data element".into());
            }
            let p = self.take(4)?;
            return Ok((ty, &p[..n]));
        }
        let n = self.u32()? as usize;
        let p = self.take(n)?;
        if first != MI_COMPRESSED {
            let pad = (8 - n % 8) % 8;
            self.take(pad.min(self.b.len() - self.i))?;
        }
        Ok((first, p))
    }
}

fn numbers(ty: u32, p: &[u8]) -> R<Vec<f64>> {
    macro_rules! conv {
        ($t:ty, $n:expr) => {
            p.chunks_exact($n)
                .map(|c| <$t>::from_le_bytes(c.try_into().unwrap()) as f64)
                .collect()
        };
    }
    Ok(match ty {
        MI_INT8 => p.iter().map(|&x| x as i8 as f64).collect(),
        MI_UINT8 | MI_UTF8 => p.iter().map(|&x| x as f64).collect(),
        MI_INT16 => conv!(i16, 2),
        MI_UINT16 => conv!(u16, 2),
        MI_INT32 => conv!(i32, 4),
        MI_UINT32 => conv!(u32, 4),
        MI_SINGLE => conv!(f32, 4),
        MI_DOUBLE => conv!(f64, 8),
        MI_INT64 => conv!(i64, 8),
        MI_UINT64 => conv!(u64, 8),
        t => return Err(format!("unsupported numeric data type {t}")),
    })
}

fn matrix(p: &[u8], depth: usize) -> R<(String, MatValue)> {
    if depth > 32 {
        return Err("nesting deeper than 32".into());
    }
    if p.is_empty() {
        return Ok((
            String::new(),
            MatValue::Numeric {
                dims: vec![0, 0],
                data: vec![],
            },
        ));
    }
    let mut c = Cursor { b: p, i: 0 };
    let (_, flags) = c.element()?;
    if flags.len() < 4 {
        return Err("bad array flags".into());
    }
    let class = flags[0];
    let (_, dims_b) = c.element()?;
    let dims: Vec<usize> = dims_b
        .chunks_exact(4)
        .map(|d| i32::from_le_bytes(d.try_into().unwrap()).max(0) as usize)
        .collect();
    let count = dims
        .iter()
        .try_fold(1usize, |a, d| a.checked_mul(*d))
        .ok_or("dimensions overflow")?;
    let (_, name_b) = c.element()?;
    let name = String::from_utf8_lossy(name_b).into_owned();
    let v = match class {
        // mxCELL
        1 => {
            let mut cells = Vec::with_capacity(count.min(1 << 16));
            for _ in 0..count {
                let (ty, sub) = c.element()?;
                if ty != MI_MATRIX {
                    return Err("cell entry is not a matrix".into());
                }
                cells.push(matrix(sub, depth + 1)?.1);
            }
            MatValue::Cell(cells)
        }
        // mxSTRUCT
        2 => {
            let (_, len_b) = c.element()?;
            let flen = len_b
                .get(..4)
                .map(|b| i32::from_le_bytes(b.try_into().unwrap()))
                .ok_or("bad field name length")?;
            let (_, names_b) = c.element()?;
            if flen <= 0 {
                return Err("bad field name length".into());
            }
            let names: Vec<String> = names_b
                .chunks(flen as usize)
                .map(|n| String::from_utf8_lossy(n).trim_end_matches('\0').to_string())
                .collect();
            let mut m = BTreeMap::new();
            // A struct array stores fields element by element; we keep the first element's.
            for k in 0..count.max(1) * names.len() {
                if c.i >= c.b.len() {
                    break;
                }
                let (ty, sub) = c.element()?;
                if ty != MI_MATRIX {
                    return Err("struct field is not a matrix".into());
                }
                let val = matrix(sub, depth + 1)?.1;
                if k < names.len() {
                    m.insert(names[k].clone(), val);
                }
            }
            MatValue::Struct(m)
        }
        // mxCHAR
        4 => {
            let (ty, d) = c.element()?;
            let codes = numbers(ty, d)?;
            MatValue::Char(codes.iter().filter_map(|&x| char::from_u32(x as u32)).collect())
        }
        // Numeric classes: double, single, int8..uint64, logical-as-uint8.
        6..=15 => {
            let (ty, d) = c.element()?;
            let data = numbers(ty, d)?;
            if data.len() != count {
                return Err(format!("array `{name}`: {} values for dimensions {dims:?}", data.len()));
            }
            MatValue::Numeric { dims, data }
        }
        other => MatValue::Unsupported(other),
    };
    Ok((name, v))
}

/// Parse a whole `.mat` file into its top-level variables.
pub fn parse(bytes: &[u8]) -> R<BTreeMap<String, MatValue>> {
    if bytes.len() < 128 {
        return Err("shorter than the 128-byte MAT-file header".into());
    }
    if !bytes[..116].starts_with(b"MATLAB 5.0 MAT-file") {
        return Err("not a MATLAB 5 MAT-file (v7.3 HDF5 files are not supported)".into());
    }
    // The endian indicator: "IM" little-endian, "MI" big-endian; anything else is damage.
    match &bytes[126..128] {
        b"IM" => {}
        b"MI" => return Err("big-endian MAT-files are not supported".into()),
        other => {
            return Err(format!(
                "damaged header: endian indicator {:?} at byte 126 is neither `IM` nor `MI`",
                String::from_utf8_lossy(other)
            ));
        }
    }
    let mut out = BTreeMap::new();
    let mut c = Cursor { b: bytes, i: 128 };
    while c.i < bytes.len() {
        if bytes.len() - c.i < 8 {
            return Err("truncated data element tag".into());
        }
        let (ty, p) = c.element()?;
        let (name, v) = match ty {
            MI_MATRIX => matrix(p, 0)?,
            MI_COMPRESSED => {
                let mut inflated = Vec::new();
                flate2::read::ZlibDecoder::new(p)
                    .take(1 << 31)
                    .read_to_end(&mut inflated)
                    .map_err(|e| format!("corrupt compressed element: {e}"))?;
                let mut ic = Cursor { b: &inflated, i: 0 };
                let (ity, ip) = ic.element()?;
                if ity != MI_MATRIX {
                    continue;
                }
                matrix(ip, 0)?
            }
            _ => continue,
        };
        out.insert(name, v);
    }
    Ok(out)
}

/// Writers for tests: a MAT-file with one struct of numeric (double) fields, optionally compressed.
pub mod write {
    use std::io::Write;

    fn el(ty: u32, payload: &[u8], out: &mut Vec<u8>) {
        out.extend_from_slice(&ty.to_le_bytes());
        out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        out.extend_from_slice(payload);
        while !out.len().is_multiple_of(8) {
            out.push(0);
        }
    }

    fn header(class: u8, dims: &[usize], name: &str, out: &mut Vec<u8>) {
        el(super::MI_UINT32, &[class, 0, 0, 0, 0, 0, 0, 0], out);
        let d: Vec<u8> = dims.iter().flat_map(|&x| (x as i32).to_le_bytes()).collect();
        el(super::MI_INT32, &d, out);
        el(super::MI_INT8, name.as_bytes(), out);
    }

    /// A double matrix (column-major `data`).
    pub fn double(name: &str, dims: &[usize], data: &[f64]) -> Vec<u8> {
        let mut m = vec![];
        header(6, dims, name, &mut m);
        let d: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        el(super::MI_DOUBLE, &d, &mut m);
        m
    }

    /// A char array.
    pub fn chars(name: &str, s: &str) -> Vec<u8> {
        let mut m = vec![];
        header(4, &[1, s.len()], name, &mut m);
        let d: Vec<u8> = s.bytes().flat_map(|c| (c as u16).to_le_bytes()).collect();
        el(super::MI_UINT16, &d, &mut m);
        m
    }

    /// A 1×1 struct named `name` with the given (field name, matrix bytes from [`double`]) fields.
    pub fn mat_file(name: &str, fields: &[(&str, Vec<u8>)], compress: bool) -> Vec<u8> {
        let mut s = vec![];
        header(2, &[1, 1], name, &mut s);
        let flen = 32usize;
        el(super::MI_INT32, &(flen as i32).to_le_bytes(), &mut s);
        let mut names = vec![];
        for (f, _) in fields {
            let mut b = f.as_bytes().to_vec();
            b.resize(flen, 0);
            names.extend(b);
        }
        el(super::MI_INT8, &names, &mut s);
        for (_, m) in fields {
            el(super::MI_MATRIX, m, &mut s);
        }
        let mut top = vec![];
        el(super::MI_MATRIX, &s, &mut top);
        let mut out = format!("{:<116}", "MATLAB 5.0 MAT-file, written by drape tests").into_bytes();
        out.extend_from_slice(&[0; 8]);
        out.extend_from_slice(&0x0100u16.to_le_bytes());
        out.extend_from_slice(b"IM");
        if compress {
            let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
            z.write_all(&top).unwrap();
            let zb = z.finish().unwrap();
            out.extend_from_slice(&super::MI_COMPRESSED.to_le_bytes());
            out.extend_from_slice(&(zb.len() as u32).to_le_bytes());
            out.extend_from_slice(&zb);
        } else {
            out.extend(top);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_struct_plain_and_compressed() {
        for compress in [false, true] {
            let f = write::mat_file(
                "info",
                &[
                    ("a", write::double("a", &[2, 3], &[1., 2., 3., 4., 5., 6.])),
                    ("g", write::double("g", &[1, 1], &[1.0])),
                    ("s", write::chars("s", "hi")),
                ],
                compress,
            );
            let m = parse(&f).unwrap();
            let info = &m["info"];
            assert_eq!(
                info.field("a"),
                Some(&MatValue::Numeric {
                    dims: vec![2, 3],
                    data: vec![1., 2., 3., 4., 5., 6.]
                })
            );
            assert_eq!(info.field("s"), Some(&MatValue::Char("hi".into())));
            for cut in [10, 130, f.len() / 2, f.len() - 3] {
                assert!(parse(&f[..cut]).is_err(), "cut at {cut} parsed");
            }
        }
    }

    /// A damaged endian indicator is damage, not "big-endian" (what it was called); a real "MI" is.
    #[test]
    fn the_endian_indicator_tells_damage_from_big_endian() {
        let f = write::mat_file("info", &[("g", write::double("g", &[1, 1], &[1.0]))], false);
        let with = |ind: &[u8; 2]| {
            let mut b = f.clone();
            b[126..128].copy_from_slice(ind);
            parse(&b).unwrap_err()
        };
        assert!(with(b"MI").contains("big-endian"));
        let e = with(b"XX");
        assert!(
            e.contains("damaged header") && e.contains("XX") && !e.contains("big-endian"),
            "{e}"
        );
    }
}
