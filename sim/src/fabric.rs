//! Fabric presets: CLOTH3D's four fabrics as mass, stretch, bending and friction parameters.

use serde::{Deserialize, Serialize};

/// Material of a garment.
///
/// Stiffnesses are physical, so a preset means the same on any mesh and at any substep count: XPBD's
/// compliance is their inverse. The bending rigidities follow from Peirce's bending length
/// c = (B / (ρ g))^⅓ as measured on such fabrics: about 10 mm for silk, 18 mm cotton shirting, 35 mm
/// denim and 50 mm garment leather.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fabric {
    pub name: String,
    /// Areal density, kg/m².
    pub density: f32,
    /// Membrane stretch stiffness, N/m (per edge of a regular mesh). Woven fabric barely stretches.
    pub stretch_stiffness: f32,
    /// Bending rigidity, N·m (moment per unit length per unit curvature).
    pub bending_rigidity: f32,
    /// Velocity damping, 1/s: the fraction of velocity lost per second to air and internal friction.
    pub damping: f32,
    /// Coulomb friction coefficient against the body.
    pub friction: f32,
}

impl Fabric {
    /// Light, cotton shirting: about 150 g/m².
    pub fn cotton() -> Self {
        Self {
            name: "cotton".into(),
            density: 0.15,
            stretch_stiffness: 3e3,
            bending_rigidity: 8.6e-6,
            damping: 0.8,
            friction: 0.5,
        }
    }
    /// Heavy, stiff twill: about 400 g/m², bends about ten times less readily than cotton.
    pub fn denim() -> Self {
        Self {
            name: "denim".into(),
            density: 0.40,
            stretch_stiffness: 1e4,
            bending_rigidity: 1.7e-4,
            damping: 1.0,
            friction: 0.6,
        }
    }
    /// Very light and limp: about 70 g/m², folds freely, slides on the skin.
    pub fn silk() -> Self {
        Self {
            name: "silk".into(),
            density: 0.07,
            stretch_stiffness: 1e3,
            bending_rigidity: 6.9e-7,
            damping: 0.5,
            friction: 0.3,
        }
    }
    /// Heavy and stiff: about 800 g/m², resists both stretch and bending strongly.
    pub fn leather() -> Self {
        Self {
            name: "leather".into(),
            density: 0.80,
            stretch_stiffness: 2e4,
            bending_rigidity: 9.8e-4,
            damping: 1.5,
            friction: 0.7,
        }
    }

    pub fn presets() -> [Fabric; 4] {
        [Self::cotton(), Self::denim(), Self::silk(), Self::leather()]
    }

    /// A preset by name (cotton, denim, silk, leather).
    pub fn by_name(name: &str) -> Option<Fabric> {
        Self::presets().into_iter().find(|f| f.name == name)
    }
}
