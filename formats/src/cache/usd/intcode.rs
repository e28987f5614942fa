//! The integer coding of the usdc ("crate") structural sections and int arrays, written from the
//! description in OpenUSD's `integerCoding.cpp` (no code taken from it):
//!
//! deltas to the previous value (the first to 0); the most common delta as an i32; 2-bit codes per value,
//! four per byte, lowest bits first (0 = the common delta, 1 = i8, 2 = i16, 3 = i32); then the non-common
//! deltas at those widths. The result is LZ4-compressed in `TfFastCompression` framing: a leading byte 0
//! ("one chunk") followed by one raw LZ4 block.

use std::collections::HashMap;

/// `TfFastCompression::CompressToBuffer` for inputs below LZ4's 2 GB block limit (all we ever write).
pub(crate) fn fast_compress(data: &[u8]) -> Vec<u8> {
    assert!(
        data.len() < 0x7E00_0000,
        "structural section over LZ4's single-block limit"
    );
    let mut out = Vec::with_capacity(1 + lz4_flex::block::get_maximum_output_size(data.len()));
    out.push(0u8);
    out.extend_from_slice(&lz4_flex::block::compress(data));
    out
}

/// Inverse of [`fast_compress`], for tests and the reader side of round trips.
#[cfg(test)]
pub(crate) fn fast_decompress(data: &[u8], size: usize) -> Vec<u8> {
    assert_eq!(data[0], 0, "multi-chunk streams are not produced by this writer");
    lz4_flex::block::decompress(&data[1..], size).expect("valid lz4 block")
}

/// Delta + 2-bit-code encoding of 32-bit integers (before compression).
pub(crate) fn encode_i32(values: &[i32]) -> Vec<u8> {
    if values.is_empty() {
        return Vec::new();
    }
    // Most common delta; ties go to the larger value, as the reference does (any choice decodes).
    let mut counts: HashMap<i32, usize> = HashMap::new();
    let (mut common, mut best, mut prev) = (0i32, 0usize, 0i32);
    for &v in values {
        let d = v.wrapping_sub(prev);
        let c = counts.entry(d).or_insert(0);
        *c += 1;
        if *c > best || (*c == best && d > common) {
            common = d;
            best = *c;
        }
        prev = v;
    }
    let n_code_bytes = (values.len() * 2).div_ceil(8);
    let mut codes = vec![0u8; n_code_bytes];
    let mut ints = Vec::with_capacity(values.len());
    prev = 0;
    for (i, &v) in values.iter().enumerate() {
        let d = v.wrapping_sub(prev);
        prev = v;
        let code: u8 = if d == common {
            0
        } else if i8::try_from(d).is_ok() {
            ints.push(d as i8 as u8);
            1
        } else if let Ok(s) = i16::try_from(d) {
            ints.extend_from_slice(&s.to_le_bytes());
            2
        } else {
            ints.extend_from_slice(&d.to_le_bytes());
            3
        };
        codes[i / 4] |= code << (2 * (i % 4));
    }
    let mut out = Vec::with_capacity(4 + codes.len() + ints.len());
    out.extend_from_slice(&common.to_le_bytes());
    out.extend_from_slice(&codes);
    out.extend_from_slice(&ints);
    out
}

/// `Sdf_IntegerCompression::CompressToBuffer`: encode, then fast-compress.
pub(crate) fn compress_i32(values: &[i32]) -> Vec<u8> {
    fast_compress(&encode_i32(values))
}

/// Decoder, written from the same description, used to test the encoder independently of usd-core.
#[cfg(test)]
pub(crate) fn decode_i32(data: &[u8], n: usize) -> Vec<i32> {
    let common = i32::from_le_bytes(data[0..4].try_into().unwrap());
    let codes = &data[4..4 + (n * 2).div_ceil(8)];
    let mut p = 4 + codes.len();
    let mut prev = 0i32;
    (0..n)
        .map(|i| {
            let d = match (codes[i / 4] >> (2 * (i % 4))) & 3 {
                0 => common,
                1 => {
                    p += 1;
                    data[p - 1] as i8 as i32
                }
                2 => {
                    p += 2;
                    i16::from_le_bytes([data[p - 2], data[p - 1]]) as i32
                }
                _ => {
                    p += 4;
                    i32::from_le_bytes(data[p - 4..p].try_into().unwrap())
                }
            };
            prev = prev.wrapping_add(d);
            prev
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_example_encodes_as_documented() {
        // The worked example in integerCoding.cpp: deltas [123, 1, 1, 100000, 0, 1, 0], common value 1,
        // codes 01 00 00 11 | 01 00 01, then int8(123) int32(100000) int8(0) int8(0). (The reference's
        // comment says 12 bytes, but its own listing adds up to 4 + 2 + 7 = 13.)
        let input = [123, 124, 125, 100125, 100125, 100126, 100126];
        let enc = encode_i32(&input);
        assert_eq!(enc.len(), 13);
        assert_eq!(&enc[0..4], &1i32.to_le_bytes());
        assert_eq!(enc[4], 0b11_00_00_01);
        assert_eq!(enc[5], 0b00_01_00_01);
        assert_eq!(enc[6], 123);
        assert_eq!(&enc[7..11], &100000i32.to_le_bytes());
        assert_eq!(&enc[11..13], &[0, 0]);
        assert_eq!(decode_i32(&enc, input.len()), input);
    }

    #[test]
    fn round_trip_all_widths_and_extremes() {
        let v: Vec<i32> = vec![
            0,
            -1,
            127,
            -128,
            300,
            -300,
            70000,
            i32::MAX,
            i32::MIN,
            5,
            5,
            5,
            0,
            -2,
            1 << 20,
        ];
        assert_eq!(decode_i32(&encode_i32(&v), v.len()), v);
        let c = compress_i32(&v);
        assert_eq!(decode_i32(&fast_decompress(&c, encode_i32(&v).len()), v.len()), v);
        assert!(encode_i32(&[]).is_empty());
    }
}
