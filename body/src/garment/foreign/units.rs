//! Units and the up axis of a garment mesh, from its size alone: a garment is 0.3–2.5 m across (shorts
//! to the arm span of a long-sleeve top in a T-pose), a range narrower than a factor of ten, so at most
//! one of metres, centimetres and millimetres makes any mesh garment-sized. A mesh 150 units across is
//! 1.5 m in centimetres, 0.15 m in millimetres (too small) and 150 m in metres (too large): centimetres.

use std::ops::RangeInclusive;

use glam::Vec3;

/// The sizes (largest bounding-box side, metres) a garment can have.
pub const GARMENT_SIZE_M: RangeInclusive<f32> = 0.3..=2.5;

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Units {
    M,
    Cm,
    Mm,
}

pub const UNITS: [Units; 3] = [Units::M, Units::Cm, Units::Mm];

impl Units {
    /// Metres per unit.
    pub fn metres(self) -> f32 {
        match self {
            Units::M => 1.0,
            Units::Cm => 0.01,
            Units::Mm => 0.001,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Units::M => "m",
            Units::Cm => "cm",
            Units::Mm => "mm",
        }
    }

    pub fn parse(s: &str) -> Option<Units> {
        UNITS.iter().copied().find(|u| u.name() == s.to_ascii_lowercase())
    }
}

/// Which file axis points up. Y up is glTF's, Maya's, Marvelous Designer's and CLO's default; Z up is
/// Blender's, 3ds Max's and most game engines'. A Z-up file maps to Y up as (x, y, z) → (x, z, −y), the
/// conversion Blender's exporters apply, so its front (−Y in Blender) becomes +Z.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum UpAxis {
    Y,
    Z,
}

impl UpAxis {
    pub fn name(self) -> &'static str {
        match self {
            UpAxis::Y => "Y",
            UpAxis::Z => "Z",
        }
    }

    pub fn parse(s: &str) -> Option<UpAxis> {
        match s {
            "Y" | "y" => Some(UpAxis::Y),
            "Z" | "z" => Some(UpAxis::Z),
            _ => None,
        }
    }

    /// A point in the file's axes → Y up.
    pub fn to_y_up(self, p: Vec3) -> Vec3 {
        match self {
            UpAxis::Y => p,
            UpAxis::Z => Vec3::new(p.x, p.z, -p.y),
        }
    }

    /// A point with Y up → the file's axes (the inverse of [`UpAxis::to_y_up`]).
    pub fn from_y_up(self, p: Vec3) -> Vec3 {
        match self {
            UpAxis::Y => p,
            UpAxis::Z => Vec3::new(p.x, -p.z, p.y),
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UnitsError {
    #[error("the mesh has no vertices")]
    Empty,
    #[error(
        "the mesh is {extent} units across, and no unit makes that a garment (0.3–2.5 m): as metres {extent} m, as centimetres {} m, as millimetres {} m; scale it in the tool it came from",
        extent * 0.01, extent * 0.001
    )]
    NoPlausibleUnits { extent: f32 },
    #[error(
        "--units {given}: the mesh would be {size:.3} m across, not a garment (0.3–2.5 m){}",
        match guess { Some((u, s)) => format!("; in {} it is {s:.2} m: give --units {} or leave --units auto", u.name(), u.name()), None => String::new() }
    )]
    Implausible {
        given: &'static str,
        size: f32,
        guess: Option<(Units, f32)>,
    },
}

/// The largest side of the mesh's bounding box, in its own units.
pub fn extent(vertices: &[Vec3]) -> f32 {
    let (lo, hi) = vertices
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(l, h), p| (l.min(*p), h.max(*p)));
    (hi - lo).max_element().max(0.0)
}

/// The units of a mesh: `given` when it makes the mesh garment-sized, else the one unit that does.
pub fn units(vertices: &[Vec3], given: Option<Units>) -> Result<Units, UnitsError> {
    if vertices.is_empty() {
        return Err(UnitsError::Empty);
    }
    let e = extent(vertices);
    let fits = |u: Units| GARMENT_SIZE_M.contains(&(e * u.metres()));
    let guess = UNITS.iter().copied().find(|&u| fits(u));
    match given {
        Some(u) if fits(u) => Ok(u),
        Some(u) => Err(UnitsError::Implausible {
            given: u.name(),
            size: e * u.metres(),
            guess: guess.map(|g| (g, e * g.metres())),
        }),
        None => guess.ok_or(UnitsError::NoPlausibleUnits { extent: e }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxed(size: f32) -> Vec<Vec3> {
        vec![Vec3::ZERO, Vec3::new(0.3 * size, size, 0.2 * size)]
    }

    #[test]
    fn sizes_pick_one_unit() {
        assert_eq!(units(&boxed(0.7), None), Ok(Units::M));
        assert_eq!(units(&boxed(150.0), None), Ok(Units::Cm));
        assert_eq!(units(&boxed(700.0), None), Ok(Units::Mm));
        assert_eq!(units(&boxed(2400.0), None), Ok(Units::Mm));
        // Between the ranges: nothing fits (2.6 to 29.9 units, 250.1 to 299.9 units).
        for s in [5.0, 26.0, 260.0, 1e5, 0.01] {
            let e = units(&boxed(s), None).unwrap_err();
            assert!(matches!(e, UnitsError::NoPlausibleUnits { .. }), "{s}: {e}");
        }
    }

    #[test]
    fn a_given_unit_is_checked_and_the_message_says_what_would_fit() {
        assert_eq!(units(&boxed(150.0), Some(Units::Cm)), Ok(Units::Cm));
        let e = units(&boxed(150.0), Some(Units::M)).unwrap_err().to_string();
        assert!(e.contains("150.000 m across") && e.contains("give --units cm"), "{e}");
    }

    #[test]
    fn z_up_round_trips_and_puts_blender_front_at_plus_z() {
        let p = Vec3::new(0.1, -0.2, 1.5);
        assert_eq!(UpAxis::Z.from_y_up(UpAxis::Z.to_y_up(p)), p);
        // Blender's front is −Y, its up +Z.
        assert_eq!(UpAxis::Z.to_y_up(Vec3::NEG_Y), Vec3::Z);
        assert_eq!(UpAxis::Z.to_y_up(Vec3::Z), Vec3::Y);
    }
}
