//! 8-bit RGB PNG encode and decode on the `png` crate (the codec the `image` crate wraps).
//!
//! Why not `image`: every PNG drape writes is plain RGB8 from its own buffers, and image 0.25 pulls
//! in a colour-management stack (moxcms, pxfm) that was about 70 of the 1,290 unit-seconds of a cold
//! build of the main command on 2 cores (notes/build-cost.md).

use std::io::{BufRead, Seek, Write};

/// An RGB8 image, row-major `[H, W, 3]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rgb8 {
    pub width: usize,
    pub height: usize,
    /// [H * W * 3]
    pub rgb: Vec<u8>,
}

impl Rgb8 {
    /// The pixel at column `x`, row `y` (row 0 is the top).
    pub fn pixel(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.width + x) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

/// Encodes `rgb` (`[H, W, 3]`, row 0 the top) as a PNG onto `out`.
pub fn encode_rgb8(out: impl Write, width: usize, height: usize, rgb: &[u8]) -> Result<(), png::EncodingError> {
    assert_eq!(rgb.len(), width * height * 3, "RGB8 buffer of {width}×{height}");
    let mut enc = png::Encoder::new(out, width as u32, height as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header()?;
    w.write_image_data(rgb)?;
    w.finish()
}

/// Decodes an 8-bit RGB or RGBA PNG (alpha dropped); other layouts are an `InvalidData` error.
pub fn decode_rgb8(input: impl BufRead + Seek) -> std::io::Result<Rgb8> {
    let invalid = |m: String| std::io::Error::new(std::io::ErrorKind::InvalidData, m);
    let decoding = |e: png::DecodingError| match e {
        png::DecodingError::IoError(e) => e,
        e => invalid(format!("not a readable PNG: {e}")),
    };
    let mut reader = png::Decoder::new(input).read_info().map_err(decoding)?;
    let mut buf = vec![0; reader.output_buffer_size().unwrap_or(0)];
    let info = reader.next_frame(&mut buf).map_err(decoding)?;
    let (width, height) = (info.width as usize, info.height as usize);
    let channels = match (info.color_type, info.bit_depth) {
        (png::ColorType::Rgb, png::BitDepth::Eight) => 3,
        (png::ColorType::Rgba, png::BitDepth::Eight) => 4,
        (c, d) => return Err(invalid(format!("a {c:?} PNG of {d:?} bits; expected 8-bit RGB"))),
    };
    let rgb = buf[..info.buffer_size()]
        .chunks_exact(info.line_size)
        .flat_map(|row| {
            row[..width * channels]
                .chunks_exact(channels)
                .flat_map(|p| [p[0], p[1], p[2]])
        })
        .collect();
    Ok(Rgb8 { width, height, rgb })
}

/// Reads an 8-bit RGB(A) PNG file.
pub fn read_rgb8(path: &std::path::Path) -> std::io::Result<Rgb8> {
    decode_rgb8(std::io::BufReader::new(std::fs::File::open(path)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgb8_round_trips_and_rows_start_at_the_top() {
        // 3×2 with odd width, so a row is not a multiple of 4 bytes.
        let rgb: Vec<u8> = (0..18).map(|i| (i * 13) as u8).collect();
        let mut bytes = Vec::new();
        encode_rgb8(&mut bytes, 3, 2, &rgb).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let back = decode_rgb8(std::io::Cursor::new(&bytes)).unwrap();
        assert_eq!((back.width, back.height), (3, 2));
        assert_eq!(back.rgb, rgb);
        assert_eq!(back.pixel(0, 1), [117, 130, 143]);
    }
}
