//! Built-in garments, made procedurally from body regions for any body shape.
//!
//! A garment is a set of body-topology vertices chosen by part and by position along the limbs and the
//! body (measured from the shaped body's rest joints, so a sleeve length of 0.5 is half the arm of every
//! body), pushed out along the vertex normals by the looseness. Skirts and dresses select rings of the
//! legs-merged topology instead.

use glam::Vec3;

use crate::garment::ease::{self, Ease, Fit};
use crate::garment::mesh::vertex_normals;
use crate::garment::parts::{Landmarks, MissingJoint, Part, along};
use crate::garment::topology::{Topology, TopologyKind};
use crate::garment::{Garment, from_mask};
use crate::model::BodyModel;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GarmentKind {
    TShirt,
    LongSleeve,
    Shorts,
    Trousers,
    Skirt,
    Dress,
}

pub const KINDS: [GarmentKind; 6] = [
    GarmentKind::TShirt,
    GarmentKind::LongSleeve,
    GarmentKind::Shorts,
    GarmentKind::Trousers,
    GarmentKind::Skirt,
    GarmentKind::Dress,
];

impl GarmentKind {
    pub fn name(self) -> &'static str {
        match self {
            GarmentKind::TShirt => "t-shirt",
            GarmentKind::LongSleeve => "long-sleeve",
            GarmentKind::Shorts => "shorts",
            GarmentKind::Trousers => "trousers",
            GarmentKind::Skirt => "skirt",
            GarmentKind::Dress => "dress",
        }
    }

    pub fn parse(s: &str) -> Option<GarmentKind> {
        KINDS
            .iter()
            .copied()
            .find(|k| k.name() == s || (s == "tshirt" && *k == GarmentKind::TShirt))
    }

    /// Skirts and dresses hang across the legs: the legs-merged topology (the skirt model).
    pub fn topology(self) -> TopologyKind {
        match self {
            GarmentKind::Skirt | GarmentKind::Dress => TopologyKind::Skirt,
            _ => TopologyKind::Body,
        }
    }

    pub fn is_top(self) -> bool {
        matches!(self, GarmentKind::TShirt | GarmentKind::LongSleeve)
    }
}

/// Shape parameters of a built-in garment.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GarmentParams {
    /// Tops: sleeve end along the arm, 0 = shoulder joint, 1 = wrist.
    pub sleeve: f32,
    /// Tops: hem height above the hips joint, metres (negative = below).
    /// Bottoms, skirts, dresses: hem along the leg, 0 = hip joint, 1 = ankle.
    pub hem: f32,
    /// Bottoms and skirts: waistband height above the hips joint, metres.
    pub waist: f32,
    /// Tops: neckline depth below the neck joint, metres.
    pub neckline: f32,
    /// The least gap from the body along its normals, metres (≥ 2 mm keeps the cloth off the skin);
    /// with [`Fit::Skin`] the only one.
    pub looseness: f32,
    /// The ease of [`Ease::of`] this kind and fit; files written before fits existed read as `skin`.
    #[serde(default)]
    pub fit: Fit,
}

impl GarmentParams {
    /// The built-in parameters of `kind` in the regular fit.
    pub fn default_for(kind: GarmentKind) -> GarmentParams {
        GarmentParams::for_fit(kind, Fit::Regular)
    }

    /// The built-in parameters of `kind` in `fit`: the clearance is 4 mm under an eased fit, and
    /// 12 mm (the whole offset) for [`Fit::Skin`], the templates as they were before ease.
    pub fn for_fit(kind: GarmentKind, fit: Fit) -> GarmentParams {
        let clearance = |skin: f32| if fit == Fit::Skin { skin } else { 0.004 };
        let p = |sleeve, hem, waist, neckline, looseness| GarmentParams {
            sleeve,
            hem,
            waist,
            neckline,
            looseness: clearance(looseness),
            fit,
        };
        match kind {
            GarmentKind::TShirt => p(0.3, -0.06, 0.0, 0.05, 0.012),
            GarmentKind::LongSleeve => p(0.92, -0.06, 0.0, 0.04, 0.012),
            GarmentKind::Shorts => p(0.0, 0.4, 0.1, 0.0, 0.012),
            GarmentKind::Trousers => p(0.0, 0.93, 0.1, 0.0, 0.012),
            GarmentKind::Skirt => p(0.0, 0.45, 0.1, 0.0, 0.01),
            GarmentKind::Dress => p(0.0, 0.55, 0.0, 0.0, 0.01),
        }
    }

    fn check(&self) -> Result<(), TemplateError> {
        let bad =
            |field: &'static str, v: f32, range: &'static str| Err(TemplateError::Param { field, value: v, range });
        if !(0.0..=1.0).contains(&self.sleeve) {
            return bad("sleeve", self.sleeve, "0..1");
        }
        if !(-0.5..=1.0).contains(&self.hem) {
            return bad("hem", self.hem, "-0.5..1");
        }
        if !(-0.2..=0.4).contains(&self.waist) {
            return bad("waist", self.waist, "-0.2..0.4");
        }
        if !(0.0..=0.3).contains(&self.neckline) {
            return bad("neckline", self.neckline, "0..0.3");
        }
        if !(0.0..=0.1).contains(&self.looseness) {
            return bad("looseness", self.looseness, "0..0.1 m");
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TemplateError {
    #[error("garment parameter `{field}` = {value} is outside {range}")]
    Param {
        field: &'static str,
        value: f32,
        range: &'static str,
    },
    #[error(transparent)]
    Joint(#[from] MissingJoint),
    #[error("the {kind} template selects {vertices} vertices; the parameters leave no garment")]
    Empty { kind: &'static str, vertices: usize },
    #[error("a {kind} goes on the {want} topology, not the {got} one")]
    Topology {
        kind: &'static str,
        want: &'static str,
        got: &'static str,
    },
}

/// Make a built-in garment on `topo` (the body topology, or the skirt one for skirts and dresses) for the
/// body shape `betas`. The garment's rest positions are returned in canonical space (β = 0): the shape
/// only decides which vertices are selected.
pub fn make(
    model: &BodyModel,
    topo: &Topology,
    kind: GarmentKind,
    params: &GarmentParams,
    betas: &[f32],
) -> Result<Garment, TemplateError> {
    params.check()?;
    if topo.kind != kind.topology() {
        return Err(TemplateError::Topology {
            kind: kind.name(),
            want: kind.topology().name(),
            got: topo.kind.name(),
        });
    }
    let shaped = topo.shaped(betas);
    let l = Landmarks::new(model, &model.joints(betas))?;
    let band_y = l.hips.y + params.waist;
    let hem_y = lerp(l.hip[0].y.min(l.hip[1].y), l.ankle[0].y.max(l.ankle[1].y), params.hem);
    let mask: Vec<bool> = match kind.topology() {
        TopologyKind::Body => shaped
            .iter()
            .zip(&topo.parts)
            .map(|(p, part)| select_body(kind, params, &l, *p, *part))
            .collect(),
        TopologyKind::Skirt => {
            let top = if kind == GarmentKind::Dress {
                f32::INFINITY
            } else {
                band_y
            };
            shaped.iter().map(|p| p.y <= top && p.y >= hem_y).collect()
        }
    };
    // Offsets along the canonical body's normals.
    let normals = vertex_normals(&topo.rest, &topo.faces);
    let rest: Vec<Vec3> = topo
        .rest
        .iter()
        .zip(&normals)
        .map(|(p, n)| *p + *n * params.looseness)
        .collect();
    let mut g = from_mask(&name(kind, params.fit), Some(kind), topo, &mask, &rest);
    if g.faces.len() < 8 {
        return Err(TemplateError::Empty {
            kind: kind.name(),
            vertices: g.num_vertices(),
        });
    }
    if params.fit != Fit::Skin {
        let pick = |all: &[Vec3]| -> Vec<Vec3> { g.vertices.iter().map(|&v| all[v as usize]).collect() };
        g.rest = ease::shape(&ease::ShapeInput {
            kind,
            ease: Ease::of(kind, params.fit),
            clearance: params.looseness,
            landmarks: &l,
            band_y,
            hem_y,
            body: &pick(&topo.rest),
            shaped: &pick(&shaped),
            normals: &pick(&normals),
            parts: &g.vertices.iter().map(|&v| topo.parts[v as usize]).collect::<Vec<_>>(),
            faces: &g.faces,
        });
    }
    Ok(g)
}

/// A built-in garment's name: the kind in the regular fit (`trousers`), else kind and fit
/// (`trousers-loose`); its files and the shipped models' cards use it.
pub fn name(kind: GarmentKind, fit: Fit) -> String {
    match fit {
        Fit::Regular => kind.name().to_string(),
        _ => format!("{}-{}", kind.name(), fit.name()),
    }
}

fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
}

/// Whether a body vertex at `p` (shaped rest position) of `part` is in a garment of `kind`.
fn select_body(kind: GarmentKind, g: &GarmentParams, l: &Landmarks, p: Vec3, part: Part) -> bool {
    let arm = |s: usize| along(p, l.shoulder[s], l.elbow[s], l.wrist[s]);
    let leg = |s: usize| along(p, l.hip[s], l.knee[s], l.ankle[s]);
    if kind.is_top() {
        // The neck hole: a ball about the neck joint, deepened in front by the neckline.
        let collar = l.neck + Vec3::new(0.0, 0.02, 0.0);
        let scoop = p.z > l.neck.z && p.x.abs() < 0.08 && p.y > l.neck.y - 0.03 - g.neckline;
        let neck = p.distance(collar) > 0.1 && !scoop;
        match part {
            Part::Torso => p.y >= l.hips.y + g.hem && neck,
            Part::ArmL => arm(0) <= g.sleeve,
            Part::ArmR => arm(1) <= g.sleeve,
            // A hem below the hip joints takes the top of the thighs too, so the hem runs straight.
            Part::LegL | Part::LegR => p.y >= l.hips.y + g.hem,
            _ => false,
        }
    } else {
        let waist = p.y <= l.hips.y + g.waist;
        match part {
            Part::Torso => waist,
            Part::LegL => waist && leg(0) <= g.hem,
            Part::LegR => waist && leg(1) <= g.hem,
            _ => false,
        }
    }
}
