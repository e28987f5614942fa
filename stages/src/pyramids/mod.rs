//! The trained pyramids a run drapes with (one per topology: the non-skirt and the skirt model, as the
//! paper has), and what each sequence keeps of them: its template and mask images and its latents.

mod device;
mod layout;
mod models;
mod sequence;

pub use device::{UnknownDevice, backend_named};
pub use layout::{at_resolution, channel_first, channel_last, tensor};
pub use models::*;
pub use sequence::SequenceModel;
