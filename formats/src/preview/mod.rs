//! Preview rendering: a small software rasteriser and PNG contact sheets of posed or draped frames.

pub mod raster;
pub mod sheet;

pub use raster::{Camera, Image, render_mesh};
pub use sheet::{ContactSheet, SheetError};
