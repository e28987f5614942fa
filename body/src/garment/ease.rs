//! Ease: how far a built-in garment stands off the body, region by region, and the well-shaped rest
//! mesh it gives (issue 15 §0).
//!
//! A garment's ease is stated as the gap from the body, in metres along the body's normals, at five
//! places a tailor measures (chest, waist, hips, thigh, upper arm) plus the shoulder, where a top rests
//! and its collar is carried. Between the places the gap is interpolated along the body and the limbs,
//! then smoothed over the mesh, so the cloth stands off evenly with no steps. A gap this size is what a
//! pattern's ease gives (the circumference ease divided by 2π: a regular t-shirt's 12-16 cm of chest
//! ease is 2-2.5 cm of gap).
//!
//! The body mesh is not a cloth mesh: it bunches vertices where a body needs detail (the crotch, the
//! nipples, the armpits: 2 mm edges beside a median of 22-28 mm), and an offset along the normals
//! pinches concave places further. Ground truth simulated on such edges spikes (a 2 mm crotch edge
//! strained 1,177 % in one frame), so the inflated surface is relaxed: every vertex moves toward the
//! centroid of its neighbours within the surface's tangent plane (the tangential smoothing of isotropic
//! remeshing, Botsch & Kobbelt 2004), and outward along the normal where the neighbours' centroid lies
//! outside it (a concavity the cloth bridges, as cloth does at the crotch and under the arms), never
//! inward (smoothing inward would shrink the cloth onto the body). The topology stays the body's: vertex
//! `i` is still topology vertex `vertices[i]`, only its rest position moves.
//!
//! What the relaxation does not fix: the largest strain in simulation stays at the crotch (90-311 % on
//! the sample clips, from 281-1,259 % before), because the body's own skinning collapses there: the
//! template glued to the skinned body strains 195 % on the walk and 631 % on the kick at the same edges,
//! and the cloth is carried by the body. Dropping the crotch 3 cm below the body made it worse (621 %
//! on the kick): a vertex further from the body moves further under the split of the thighs' skinning
//! weights. (notes/training.md, session 11.)

use glam::Vec3;

use crate::garment::mesh::vertex_normals;
use crate::garment::parts::{Landmarks, Part, along};
use crate::garment::template::GarmentKind;
use crate::garment::{Garment, Topology};

/// How a built-in garment fits: its ease, from the body out.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Fit {
    /// The body surface pushed out by the looseness alone, unrelaxed: the templates before ease
    /// (kept to compare against, and what garment files written before ease were made as).
    #[default]
    Skin,
    Fitted,
    Regular,
    Loose,
}

pub const FITS: [Fit; 4] = [Fit::Skin, Fit::Fitted, Fit::Regular, Fit::Loose];

impl Fit {
    pub fn name(self) -> &'static str {
        match self {
            Fit::Skin => "skin",
            Fit::Fitted => "fitted",
            Fit::Regular => "regular",
            Fit::Loose => "loose",
        }
    }

    pub fn parse(s: &str) -> Option<Fit> {
        FITS.iter().copied().find(|f| f.name() == s)
    }
}

/// The gap between garment and body, metres along the body's normals, at the places a fit is stated.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Ease {
    /// Tops: on top of the shoulders and at the collar (the cloth rests there; the collar is carried).
    pub shoulder: f32,
    pub chest: f32,
    /// Bottoms and skirts: at the waistband (which grips: small).
    pub waist: f32,
    pub hips: f32,
    /// Bottoms: the legs from the upper thigh down (trousers get `flare` more at the ankle).
    /// Skirts and dresses: the gap at the hem (an A-line widens from the hips to it).
    pub thigh: f32,
    pub upper_arm: f32,
    /// Bottoms: extra gap at the ankle over the thigh's (a straight leg stands off the calf).
    pub flare: f32,
}

impl Ease {
    /// The stated ease of a garment kind in a fit (`Skin`: none). Figures in cm, from common pattern
    /// ease (regular t-shirt chest 12-16 cm, trousers hip 5-8 cm, thigh 10-14 cm of circumference).
    pub fn of(kind: GarmentKind, fit: Fit) -> Ease {
        let s = match fit {
            Fit::Skin => return Ease::default(),
            Fit::Fitted => 0.5f32,
            Fit::Regular => 1.0,
            Fit::Loose => 1.8,
        };
        let cm = |shoulder: f32, chest: f32, waist: f32, hips: f32, thigh: f32, upper_arm: f32, flare: f32| Ease {
            // The parts that grip or carry (shoulder, waistband) change little with the fit.
            shoulder: 0.01 * shoulder * s.min(1.2),
            chest: 0.01 * chest * s,
            waist: 0.01 * waist * s.sqrt(),
            hips: 0.01 * hips * s,
            thigh: 0.01 * thigh * s,
            upper_arm: 0.01 * upper_arm * s,
            flare: 0.01 * flare * s,
        };
        match kind {
            GarmentKind::TShirt | GarmentKind::LongSleeve => cm(0.6, 2.2, 2.8, 3.0, 0.0, 1.8, 0.0),
            GarmentKind::Trousers => cm(0.0, 0.0, 0.4, 1.2, 2.4, 0.0, 1.5),
            GarmentKind::Shorts => cm(0.0, 0.0, 0.4, 1.2, 3.0, 0.0, 0.0),
            GarmentKind::Skirt => cm(0.0, 0.0, 0.4, 1.2, 5.0, 0.0, 0.0),
            GarmentKind::Dress => cm(0.6, 1.6, 2.0, 1.8, 5.0, 0.0, 0.0),
        }
    }
}

/// Heights and joints the ease is interpolated between, for one body shape.
struct Levels<'a> {
    l: &'a Landmarks,
    /// The body's waist (narrowest), a little above the hips joint.
    waist_y: f32,
    /// Where the chest ease holds from (the bust line).
    chest_y: f32,
    /// Where the shoulder ease holds from up.
    shoulder_y: f32,
    /// Bottoms and skirts: their waistband.
    band_y: f32,
    /// Skirts and dresses: the hem height.
    hem_y: f32,
}

impl<'a> Levels<'a> {
    fn new(l: &'a Landmarks, band_y: f32, hem_y: f32) -> Levels<'a> {
        Levels {
            l,
            waist_y: l.hips.y + 0.12,
            chest_y: l.shoulder[0].y.min(l.shoulder[1].y) - 0.13,
            shoulder_y: l.shoulder[0].y.max(l.shoulder[1].y) + 0.02,
            band_y,
            hem_y,
        }
    }
}

/// [N] the ease of each garment vertex (metres), from its body position `p` [N] (shaped rest) and part.
fn stated_gap(kind: GarmentKind, e: &Ease, lv: &Levels, p: Vec3, part: Part, normal: Vec3) -> f32 {
    let l = lv.l;
    // 0 at `a`, 1 at `b`, clamped, smooth.
    let ramp = |y: f32, a: f32, b: f32| {
        let t = ((y - a) / (b - a)).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    };
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    // A limb's inner side faces the other limb or the torso: less gap there, so two inflated tubes
    // do not cross between the thighs or under the arms.
    let inner = |side: usize| {
        let toward_mid = if side == 0 { -normal.x } else { normal.x };
        // Left (index 0) is +x on the default body.
        let toward_mid = if l.hip[0].x > l.hip[1].x {
            toward_mid
        } else {
            -toward_mid
        };
        1.0 - 0.6 * toward_mid.clamp(0.0, 1.0)
    };
    let torso_top = |y: f32| {
        // Hips → waist → chest → shoulder, bottom up.
        let g = lerp(e.hips, e.waist, ramp(y, l.hips.y - 0.02, lv.waist_y));
        let g = lerp(g, e.chest, ramp(y, lv.waist_y, lv.chest_y));
        lerp(g, e.shoulder, ramp(y, lv.chest_y, lv.shoulder_y))
    };
    match kind {
        GarmentKind::TShirt | GarmentKind::LongSleeve => match part {
            Part::ArmL | Part::ArmR => {
                let s = usize::from(part == Part::ArmR);
                let t = along(p, l.shoulder[s], l.elbow[s], l.wrist[s]);
                let g = lerp(e.shoulder, e.upper_arm, ramp(t, 0.0, 0.15));
                // The forearm of a long sleeve: a little less than the upper arm.
                lerp(g, 0.8 * e.upper_arm, ramp(t, 0.5, 0.8)) * inner(s)
            }
            _ => torso_top(p.y),
        },
        GarmentKind::Shorts | GarmentKind::Trousers => {
            let top = lerp(e.hips, e.waist, ramp(p.y, l.hips.y - 0.03, lv.band_y));
            match part {
                Part::LegL | Part::LegR => {
                    let s = usize::from(part == Part::LegR);
                    let t = along(p, l.hip[s], l.knee[s], l.ankle[s]);
                    let g = lerp(top, e.thigh, ramp(t, 0.0, 0.2));
                    (g + e.flare * ramp(t, 0.5, 1.0)) * inner(s)
                }
                _ => top,
            }
        }
        GarmentKind::Skirt => {
            let g = lerp(e.hips, e.waist, ramp(p.y, l.hips.y - 0.03, lv.band_y));
            lerp(g, e.thigh, ramp(p.y, l.hips.y - 0.05, lv.hem_y))
        }
        GarmentKind::Dress => {
            let g = torso_top(p.y);
            lerp(g, e.thigh, ramp(p.y, l.hips.y - 0.05, lv.hem_y))
        }
    }
}

/// The places a fit is stated at, in the order [`measure`] reports them.
pub const PLACES: [&str; 5] = ["chest", "waist", "hips", "thigh", "upper arm"];

/// How a garment stands off the body and how its triangles are shaped: what `drape garment make`
/// prints and the templates' tests bound.
#[derive(Clone, Debug, PartialEq)]
pub struct FitReport {
    /// Mean gap (metres, along the body normals) of the garment's vertices at each of [`PLACES`];
    /// `None` where the garment does not reach the place.
    pub gap: [Option<f32>; 5],
    /// Edge lengths, metres: shortest, median, longest.
    pub edge_min: f32,
    pub edge_median: f32,
    pub edge_max: f32,
}

/// The [`FitReport`] of garment `g` on its topology `topo` (canonical space).
pub fn measure_garment(l: &Landmarks, topo: &Topology, g: &Garment) -> FitReport {
    let normals = vertex_normals(&topo.rest, &topo.faces);
    let pick = |a: &[Vec3]| -> Vec<Vec3> { g.vertices.iter().map(|&v| a[v as usize]).collect() };
    let parts: Vec<Part> = g.vertices.iter().map(|&v| topo.parts[v as usize]).collect();
    measure(l, &g.rest, &pick(&topo.rest), &pick(&normals), &parts, &g.faces)
}

/// The [`FitReport`] of a garment: `rest` [N] its rest positions, `body` and `normals` [N] its
/// vertices' canonical body positions and normals, `parts` [N], `faces` [F] over the N vertices.
pub fn measure(
    l: &Landmarks,
    rest: &[Vec3],
    body: &[Vec3],
    normals: &[Vec3],
    parts: &[Part],
    faces: &[[u32; 3]],
) -> FitReport {
    // The heights `shape` interpolates between (band and hem are not measured).
    let Levels { chest_y, waist_y, .. } = Levels::new(l, 0.0, 0.0);
    let mut sum = [(0.0f64, 0usize); 5];
    for i in 0..rest.len() {
        let (b, part) = (body[i], parts[i]);
        let gap = (rest[i] - b).dot(normals[i]);
        let band = |y: f32| (b.y - y).abs() < 0.02;
        let limb = |t: f32| (0.2..0.35).contains(&t);
        let place = match part {
            Part::Torso if band(chest_y) => Some(0),
            Part::Torso if band(waist_y) => Some(1),
            Part::Torso | Part::LegL | Part::LegR if band(l.hips.y) => Some(2),
            Part::LegL | Part::LegR => {
                let s = usize::from(part == Part::LegR);
                limb(along(b, l.hip[s], l.knee[s], l.ankle[s])).then_some(3)
            }
            Part::ArmL | Part::ArmR => {
                let s = usize::from(part == Part::ArmR);
                limb(along(b, l.shoulder[s], l.elbow[s], l.wrist[s])).then_some(4)
            }
            _ => None,
        };
        if let Some(k) = place {
            sum[k].0 += gap as f64;
            sum[k].1 += 1;
        }
    }
    let mut edges: Vec<f32> = crate::garment::mesh::unique_edges(faces)
        .iter()
        .map(|&(a, b)| rest[a as usize].distance(rest[b as usize]))
        .collect();
    edges.sort_by(f32::total_cmp);
    FitReport {
        gap: sum.map(|(s, n)| (n >= 8).then(|| (s / n as f64) as f32)),
        edge_min: edges.first().copied().unwrap_or(0.0),
        edge_median: edges.get(edges.len() / 2).copied().unwrap_or(0.0),
        edge_max: edges.last().copied().unwrap_or(0.0),
    }
}

/// Inputs of [`shape`]: the garment's vertices on its topology.
pub struct ShapeInput<'a> {
    pub kind: GarmentKind,
    pub ease: Ease,
    /// Minimum gap everywhere (the template's looseness), metres.
    pub clearance: f32,
    pub landmarks: &'a Landmarks,
    /// Bottoms and skirts: waistband height; skirts and dresses: hem height (metres, shaped rest).
    pub band_y: f32,
    pub hem_y: f32,
    /// [N] canonical body positions of the garment's vertices (topology rest, β = 0).
    pub body: &'a [Vec3],
    /// [N] the shaped body positions the regions are read from (β of the garment).
    pub shaped: &'a [Vec3],
    /// [N] canonical body normals at those vertices (unit).
    pub normals: &'a [Vec3],
    /// [N] body part of each vertex.
    pub parts: &'a [Part],
    /// [F] the garment's triangles over its N vertices.
    pub faces: &'a [[u32; 3]],
}

/// Relaxation sweeps and step: enough for the 2 mm edges to reach a third of the median, few enough
/// that vertices slide no more than a couple of centimetres (their UV atlas position stays their body
/// vertex's).
const SWEEPS: usize = 40;
const STEP: f32 = 0.5;
/// Edges shorter than this share of the garment's median are pushed apart by the relaxation.
const SHORT: f32 = 0.45;
/// Taubin's weights (λ > 0 smooths, μ < −λ undoes the shrinkage; pass band k ≈ 0.1).
const TAUBIN_LAMBDA: f32 = 0.5;
const TAUBIN_MU: f32 = -0.53;
/// Sweeps of averaging of the body's normals before the offset.
const NORMAL_SMOOTHING: usize = 8;
/// Sweeps of smoothing of the stated gap over the mesh (so region boundaries leave no step).
const GAP_SMOOTHING: usize = 12;

/// The garment's rest positions with ease: the stated gap per vertex, smoothed, along the body's
/// normals, then relaxed into well-shaped triangles (module doc).
pub fn shape(inp: &ShapeInput) -> Vec<Vec3> {
    let n = inp.body.len();
    let l = inp.landmarks;
    let lv = Levels::new(l, inp.band_y, inp.hem_y);
    let neighbours = neighbours(n, inp.faces);
    let boundary = boundary_neighbours(n, inp.faces);
    // The stated gap, then smoothed (Jacobi, half a step toward the neighbours' mean).
    let mut gap: Vec<f32> = (0..n)
        .map(|i| stated_gap(inp.kind, &inp.ease, &lv, inp.shaped[i], inp.parts[i], inp.normals[i]))
        .collect();
    for _ in 0..GAP_SMOOTHING {
        gap = (0..n)
            .map(|i| {
                let nb = &neighbours[i];
                if nb.is_empty() {
                    return gap[i];
                }
                let m = nb.iter().map(|&j| gap[j as usize]).sum::<f32>() / nb.len() as f32;
                0.5 * (gap[i] + m)
            })
            .collect();
    }
    let gap: Vec<f32> = gap.iter().map(|g| g.max(inp.clearance)).collect();
    // The body's normals smoothed over the garment: an offset along the raw normals would blow every
    // small bump of the body (a nipple, a crease) up into a spike as large as the gap.
    let mut dir = inp.normals.to_vec();
    for _ in 0..NORMAL_SMOOTHING {
        dir = (0..n)
            .map(|i| (dir[i] + neighbours[i].iter().map(|&j| dir[j as usize]).sum::<Vec3>()).normalize_or(dir[i]))
            .collect();
    }
    let mut p: Vec<Vec3> = (0..n).map(|i| inp.body[i] + dir[i] * gap[i]).collect();
    let laplacian = |p: &[Vec3], i: usize| -> Vec3 {
        // Boundary vertices see only their boundary neighbours (hems stay hems).
        let nb = if boundary[i].is_empty() {
            &neighbours[i]
        } else {
            &boundary[i]
        };
        if nb.is_empty() {
            return Vec3::ZERO;
        }
        nb.iter().map(|&j| p[j as usize]).sum::<Vec3>() / nb.len() as f32 - p[i]
    };
    let edges = crate::garment::mesh::unique_edges(inp.faces);
    let mut lengths: Vec<f32> = edges
        .iter()
        .map(|&(a, b)| inp.body[a as usize].distance(inp.body[b as usize]))
        .collect();
    lengths.sort_by(f32::total_cmp);
    let short = SHORT * lengths.get(lengths.len() / 2).copied().unwrap_or(0.0);
    for _ in 0..SWEEPS {
        // Taubin's λ|μ pair: smooths the body's detail out of the cloth without shrinking it.
        for w in [TAUBIN_LAMBDA, TAUBIN_MU] {
            p = (0..n).map(|i| p[i] + laplacian(&p, i) * w).collect();
        }
        // Tangential relaxation: evens the triangles out within the surface, and pushes the ends of
        // every edge shorter than `SHORT` × the median apart (a Laplacian alone spreads a dense patch
        // of the body mesh, such as the nipples' 33 vertices within 2 cm, only by slow diffusion).
        let normals = vertex_normals(&p, inp.faces);
        let mut push = vec![Vec3::ZERO; n];
        for &(a, b) in &edges {
            let (a, b) = (a as usize, b as usize);
            let d = p[b] - p[a];
            let len = d.length();
            if len < short && len > 0.0 {
                let m = d * (0.25 * (short - len) / len);
                push[a] -= m;
                push[b] += m;
            }
        }
        p = (0..n)
            .map(|i| {
                let d = laplacian(&p, i) * STEP + if boundary[i].is_empty() { push[i] } else { Vec3::ZERO };
                let nn = normals[i];
                let mut q = p[i] + (d - nn * d.dot(nn));
                // Never closer to the body than half the stated gap (measured along the smoothed
                // normal of the vertex's own body point: the slides are short against the body's
                // curvature); less than the whole gap, so the cloth bridges the body's small bumps.
                let off = (q - inp.body[i]).dot(dir[i]);
                let floor = inp.clearance.max(0.5 * gap[i]);
                if off < floor {
                    q += dir[i] * (floor - off);
                }
                q
            })
            .collect();
    }
    p
}

/// [N] each vertex's neighbours over the faces' edges.
fn neighbours(n: usize, faces: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut nb = vec![Vec::new(); n];
    for f in faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            nb[a as usize].push(b);
            nb[b as usize].push(a);
        }
    }
    for v in &mut nb {
        v.sort_unstable();
        v.dedup();
    }
    nb
}

/// [N] each boundary vertex's neighbours along the boundary (edges with one face); empty for inner
/// vertices.
fn boundary_neighbours(n: usize, faces: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut count = std::collections::HashMap::<(u32, u32), u32>::new();
    for f in faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            *count.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let mut nb = vec![Vec::new(); n];
    for (&(a, b), &c) in &count {
        if c == 1 {
            nb[a as usize].push(b);
            nb[b as usize].push(a);
        }
    }
    nb
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_parse_by_name() {
        for f in FITS {
            assert_eq!(Fit::parse(f.name()), Some(f));
        }
        assert_eq!(Fit::parse("baggy"), None);
    }

    #[test]
    fn looser_fits_stand_further_off() {
        for kind in crate::garment::template::KINDS {
            let [s, f, r, l] = FITS.map(|fit| Ease::of(kind, fit));
            assert_eq!(s, Ease::default());
            assert!(f.hips > 0.0 && f.hips < r.hips && r.hips < l.hips, "{kind:?}");
        }
    }
}
