//! PNG contact sheets: a grid of equally sized tiles (one column per frame, one row per view).

use std::path::{Path, PathBuf};

use super::raster::Image;

#[derive(Debug, thiserror::Error)]
pub enum SheetError {
    #[error("{message}")]
    File { path: PathBuf, message: String },
    #[error("{}: cannot write the PNG", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: png::EncodingError,
    },
    #[error("contact sheet: tile {index} is {got_w}×{got_h}, the sheet's tiles are {want_w}×{want_h}")]
    TileSize {
        index: usize,
        got_w: usize,
        got_h: usize,
        want_w: usize,
        want_h: usize,
    },
}

/// Tiles laid out row-major in a `columns`-wide grid with a 2-pixel gutter.
pub struct ContactSheet {
    pub tile_width: usize,
    pub tile_height: usize,
    pub columns: usize,
    pub tiles: Vec<Image>,
}

const GUTTER: usize = 2;

impl ContactSheet {
    pub fn new(tile_width: usize, tile_height: usize, columns: usize) -> ContactSheet {
        ContactSheet {
            tile_width,
            tile_height,
            columns: columns.max(1),
            tiles: vec![],
        }
    }

    pub fn push(&mut self, tile: Image) -> Result<(), SheetError> {
        if tile.width != self.tile_width || tile.height != self.tile_height {
            return Err(SheetError::TileSize {
                index: self.tiles.len(),
                got_w: tile.width,
                got_h: tile.height,
                want_w: self.tile_width,
                want_h: self.tile_height,
            });
        }
        self.tiles.push(tile);
        Ok(())
    }

    /// Compose the grid into one image.
    pub fn compose(&self) -> Image {
        let rows = self.tiles.len().div_ceil(self.columns).max(1);
        let cols = self.columns.min(self.tiles.len().max(1));
        let w = cols * (self.tile_width + GUTTER) + GUTTER;
        let h = rows * (self.tile_height + GUTTER) + GUTTER;
        let mut out = Image::new(w, h, [40, 40, 40]);
        for (i, t) in self.tiles.iter().enumerate() {
            let (ox, oy) = (
                GUTTER + (i % self.columns) * (self.tile_width + GUTTER),
                GUTTER + (i / self.columns) * (self.tile_height + GUTTER),
            );
            for y in 0..t.height {
                let src = &t.rgb[y * t.width * 3..(y + 1) * t.width * 3];
                let d = ((oy + y) * w + ox) * 3;
                out.rgb[d..d + src.len()].copy_from_slice(src);
            }
        }
        out
    }

    /// Write the composed sheet as an RGB PNG, through a hidden temporary renamed into place once
    /// complete and synced (a full disk leaves no partial PNG under the final name, and no temporary).
    pub fn write_png(&self, path: &Path) -> Result<(), SheetError> {
        let img = self.compose();
        let file = |e: crate::atomic::WriteError| SheetError::File {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let mut f = crate::atomic::AtomicFile::create(path).map_err(file)?;
        crate::image::png::encode_rgb8(f.out(), img.width, img.height, &img.rgb).map_err(|source| {
            SheetError::Write {
                path: path.to_path_buf(),
                source,
            }
        })?;
        f.commit().map_err(file)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn composes_grid_and_writes_png() {
        let mut s = ContactSheet::new(4, 3, 2);
        for c in [[255, 0, 0], [0, 255, 0], [0, 0, 255]] {
            s.push(Image::new(4, 3, c)).unwrap();
        }
        assert!(s.push(Image::new(5, 3, [0, 0, 0])).is_err());
        let img = s.compose();
        assert_eq!((img.width, img.height), (2 * 6 + 2, 2 * 5 + 2));
        let px = |x: usize, y: usize| img.rgb[(y * img.width + x) * 3..(y * img.width + x) * 3 + 3].to_vec();
        assert_eq!(px(2, 2), vec![255, 0, 0]);
        assert_eq!(px(8, 2), vec![0, 255, 0]);
        assert_eq!(px(2, 7), vec![0, 0, 255]);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.png");
        s.write_png(&p).unwrap();
        let back = crate::image::png::read_rgb8(&p).unwrap();
        assert_eq!(back.width, img.width);
        assert_eq!(back.rgb, img.rgb, "the PNG holds the composed pixels");
        // Written through a temporary that is gone once the PNG is in place.
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        assert_eq!(names, ["s.png"]);
        // A folder that is not there: an error naming the file and the OS's reason, nothing written.
        let e = s.write_png(&dir.path().join("no/such/s.png")).unwrap_err().to_string();
        assert!(e.contains("no/such/s.png") && e.contains("No such file"), "{e}");
    }
}
