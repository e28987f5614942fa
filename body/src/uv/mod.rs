//! UV images of garments and bodies on the front/back atlas (DESIGN.md §2).
//!
//! - [`atlas`]: the fixed layout, one per topology, and its quality metrics.
//! - [`chart`]: the cut of the atlas surface into front and back disks.
//! - [`flatten`]: one disk onto its half's square, fold-free (Tutte, then SLIM).
//! - [`preview`]: pictures of an atlas (position with the mesh, distortion heat map).
//! - [`raster`]: per-vertex values → image under the garment mask, holes inpainted.
//! - [`resample`]: the pyramid's lower resolutions (nearest background fill, bicubic, mask).
//! - [`reconstruct`]: image → per-vertex values at any resolution.
//! - [`encode`]: the four images of one frame (garment unposed, template, posed body, normals).

pub mod atlas;
pub mod chart;
pub mod encode;
pub mod flatten;
pub mod preview;
pub mod raster;
pub mod reconstruct;
pub mod resample;
pub mod texture;

pub use atlas::{AtlasError, AtlasMetrics, UvAtlas};
pub use raster::RasterPlan;

/// A UV image `[H, W, C]` row-major with its mask `[H, W]` (1 inside the garment, 0 outside; values
/// outside are 0).
#[derive(Clone, Debug, PartialEq)]
pub struct UvImage {
    pub height: usize,
    pub width: usize,
    pub channels: usize,
    /// [H * W * C]
    pub data: Vec<f32>,
    /// [H * W]
    pub mask: Vec<f32>,
}

impl UvImage {
    pub fn new(height: usize, width: usize, channels: usize) -> UvImage {
        UvImage {
            height,
            width,
            channels,
            data: vec![0.0; height * width * channels],
            mask: vec![0.0; height * width],
        }
    }

    pub fn px(&self, y: usize, x: usize) -> &[f32] {
        let i = (y * self.width + x) * self.channels;
        &self.data[i..i + self.channels]
    }

    /// The pyramid's resolutions, H × W: 512 × 256 down to 64 × 32.
    pub const LEVELS: [(usize, usize); 4] = [(512, 256), (256, 128), (128, 64), (64, 32)];
}
