//! Loading the garment a simulation drapes, and the fabric by name.

use super::{GarmentSpec, SimulateError};
use drape_body::BodyModel;
use drape_body::garment::mesh::CornerUv;
use drape_body::garment::{Garment, Topology};
use drape_sim::Fabric;

/// A garment and the topology it lives on.
pub struct LoadedGarment {
    pub garment: Garment,
    pub topology: Topology,
    /// Texture coordinates per face corner (the OBJ's own or the atlas layout).
    pub uv: Option<CornerUv>,
    /// The body mesh's, for caches that carry the body.
    pub body_uv: Option<CornerUv>,
}

/// Make or read the garment of `spec` on `model` (β = 0 template, as `drape garment make`; a raw OBJ
/// is registered) — the same loading as `drape run` ([`crate::garment::BodyAssets::garment`]).
pub fn load_garment(model: &BodyModel, spec: &GarmentSpec) -> Result<LoadedGarment, SimulateError> {
    let assets = crate::garment::BodyAssets::new(model.clone());
    let lg = assets.garment(spec)?;
    Ok(LoadedGarment {
        garment: lg.garment,
        topology: lg.topology.topology.clone(),
        uv: lg.uv,
        body_uv: assets.body_uv().cloned(),
    })
}

pub fn fabric(name: &str) -> Result<Fabric, SimulateError> {
    Fabric::by_name(name).ok_or_else(|| SimulateError::Fabric(name.to_string()))
}
