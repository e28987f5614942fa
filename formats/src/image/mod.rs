//! UV images on disk: float32 OpenEXR (exact values, for programs) and 8-bit PNG (for people).
//!
//! A [`FloatImage`] is row-major `[H, W, C]` f32 with C ≤ 4. EXR files keep every bit: RGB(A) channels
//! of 32-bit floats, lossless compression. PNGs map a value range linearly to 0..255 per channel and are
//! only a picture of the data; nothing reads them back for numbers.

use std::path::{Path, PathBuf};

pub mod png;

/// A float image, `[H, W, C]` row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct FloatImage {
    pub height: usize,
    pub width: usize,
    pub channels: usize,
    /// [H * W * C]
    pub data: Vec<f32>,
}

impl FloatImage {
    pub fn new(height: usize, width: usize, channels: usize) -> FloatImage {
        FloatImage {
            height,
            width,
            channels,
            data: vec![0.0; height * width * channels],
        }
    }

    pub fn get(&self, y: usize, x: usize, c: usize) -> f32 {
        self.data[(y * self.width + x) * self.channels + c]
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error("{}: cannot write EXR: {message}", path.display())]
    ExrWrite { path: PathBuf, message: String },
    #[error("{}: cannot read EXR: {message}", path.display())]
    ExrRead { path: PathBuf, message: String },
    #[error("{}: cannot write PNG: {message}", path.display())]
    Png { path: PathBuf, message: String },
    #[error("{}: {channels} channels; EXR/PNG UV images hold 1 to 4", path.display())]
    Channels { path: PathBuf, channels: usize },
    #[error(transparent)]
    Write(#[from] crate::atomic::WriteError),
}

/// Write an image as a float32 EXR: channels R, G, B (missing ones 0) and A (only when C = 4).
pub fn write_exr(path: &Path, img: &FloatImage) -> Result<(), ImageError> {
    if img.channels == 0 || img.channels > 4 {
        return Err(ImageError::Channels {
            path: path.to_path_buf(),
            channels: img.channels,
        });
    }
    // Written under a temporary name, renamed into place once complete and synced (crate::atomic).
    let file = crate::atomic::AtomicFile::reserve(path);
    let tmp = file.tmp_path().to_path_buf();
    let c = img.channels;
    let px = |x: usize, y: usize, k: usize| {
        if k < c {
            img.data[(y * img.width + x) * c + k]
        } else {
            0.0
        }
    };
    let res = if c == 4 {
        exr::prelude::write_rgba_file(&tmp, img.width, img.height, |x, y| {
            (px(x, y, 0), px(x, y, 1), px(x, y, 2), px(x, y, 3))
        })
    } else {
        exr::prelude::write_rgb_file(&tmp, img.width, img.height, |x, y| {
            (px(x, y, 0), px(x, y, 1), px(x, y, 2))
        })
    };
    res.map_err(|e| ImageError::ExrWrite {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    file.commit()?;
    Ok(())
}

/// Read the first RGBA layer of an EXR as a 4-channel f32 image (alpha 1 where the file has none).
pub fn read_exr(path: &Path) -> Result<FloatImage, ImageError> {
    let img = exr::prelude::read_first_rgba_layer_from_file(
        path,
        |size, _| FloatImage::new(size.height(), size.width(), 4),
        |im: &mut FloatImage, pos, (r, g, b, a): (f32, f32, f32, f32)| {
            let i = (pos.y() * im.width + pos.x()) * 4;
            im.data[i..i + 4].copy_from_slice(&[r, g, b, a]);
        },
    )
    .map_err(|e| ImageError::ExrRead {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(img.layer_data.channel_data.pixels)
}

/// Write channels 0..min(C, 3) as an 8-bit RGB PNG, value `lo[k]..hi[k]` → 0..255; pixels where `mask`
/// (`[H * W]`, if given) is 0 are drawn in `background`.
pub fn write_png(
    path: &Path,
    img: &FloatImage,
    lo: [f32; 3],
    hi: [f32; 3],
    mask: Option<&[f32]>,
    background: [u8; 3],
) -> Result<(), ImageError> {
    if img.channels == 0 || img.channels > 4 {
        return Err(ImageError::Channels {
            path: path.to_path_buf(),
            channels: img.channels,
        });
    }
    let mut buf = vec![0u8; img.width * img.height * 3]; // [H, W, 3]
    for y in 0..img.height {
        for x in 0..img.width {
            let on = mask.is_none_or(|m| m[y * img.width + x] > 0.0);
            let mut rgb = background;
            if on {
                for (k, out) in rgb.iter_mut().enumerate() {
                    let v = if k < img.channels {
                        img.get(y, x, k)
                    } else {
                        img.get(y, x, 0)
                    };
                    let t = ((v - lo[k]) / (hi[k] - lo[k]).max(1e-12)).clamp(0.0, 1.0);
                    *out = (t * 255.0).round() as u8;
                }
            }
            buf[(y * img.width + x) * 3..][..3].copy_from_slice(&rgb);
        }
    }
    let mut file = crate::atomic::AtomicFile::create(path)?;
    png::encode_rgb8(file.out(), img.width, img.height, &buf).map_err(|e| ImageError::Png {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    file.commit()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exr_round_trip_is_bit_exact() {
        let dir = tempfile::tempdir().unwrap();
        for c in [3usize, 4] {
            let mut img = FloatImage::new(5, 7, c);
            for (i, v) in img.data.iter_mut().enumerate() {
                // Values no 16-bit float could hold, negatives and tiny magnitudes.
                *v = (i as f32 * 0.123_456_79).sin() * 1.000_001 + if i % 5 == 0 { 1e-7 } else { -0.3 };
            }
            let p = dir.path().join(format!("t{c}.exr"));
            write_exr(&p, &img).unwrap();
            let back = read_exr(&p).unwrap();
            assert_eq!((back.height, back.width), (5, 7));
            for y in 0..5 {
                for x in 0..7 {
                    for k in 0..c {
                        assert_eq!(
                            back.get(y, x, k).to_bits(),
                            img.get(y, x, k).to_bits(),
                            "({y}, {x}, {k})"
                        );
                    }
                }
            }
            assert_eq!(
                std::fs::read_dir(dir.path()).unwrap().count(),
                c - 2,
                "a temporary was left"
            );
        }
    }

    #[test]
    fn png_maps_range_and_mask() {
        let dir = tempfile::tempdir().unwrap();
        let mut img = FloatImage::new(1, 2, 3);
        img.data = vec![0.0, 0.5, 1.0, 1.0, 1.0, 1.0];
        let p = dir.path().join("t.png");
        write_png(&p, &img, [0.0; 3], [1.0; 3], Some(&[1.0, 0.0]), [9, 9, 9]).unwrap();
        let back = png::read_rgb8(&p).unwrap();
        assert_eq!(back.pixel(0, 0), [0, 128, 255]);
        assert_eq!(back.pixel(1, 0), [9, 9, 9]);
    }

    #[test]
    fn bad_channel_count_and_missing_file_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let e = write_exr(&dir.path().join("x.exr"), &FloatImage::new(1, 1, 5)).unwrap_err();
        assert!(e.to_string().contains("5 channels"), "{e}");
        let e = read_exr(&dir.path().join("missing.exr")).unwrap_err();
        assert!(e.to_string().contains("missing.exr"), "{e}");
    }
}
