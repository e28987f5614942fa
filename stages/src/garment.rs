//! Garments as a job names them: a built-in kind (`t-shirt`), a registered garment OBJ (with its
//! `NAME.garment.json` mask beside it), or a user's raw OBJ in rest pose, registered on the body now.
//! Also the body's two topologies and their atlases, made once per body and shared by every item.

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use drape_body::BodyModel;
use drape_body::garment::mesh::CornerUv;
use drape_body::garment::{
    self, Fit, Garment, GarmentKind, GarmentParams, Topology, TopologyKind, file, mesh, parts::Landmarks, register,
    template,
};
use drape_body::uv::{UvAtlas, texture};
use glam::Vec3;

/// Why a garment could not be put on the body; every variant names the garment.
#[derive(Debug, thiserror::Error)]
pub enum GarmentError {
    #[error(
        "unknown garment `{spec}`: expected t-shirt, long-sleeve, shorts, trousers, skirt, dress or a garment .obj"
    )]
    Unknown { spec: String },
    #[error("garment `{spec}`: unknown fit `{fit}` (expected skin, fitted, regular or loose)")]
    Fit { spec: String, fit: String },
    #[error("garment {path}: {message}")]
    Load { path: PathBuf, message: String },
    #[error("garment `{spec}`: {message}")]
    Make { spec: String, message: String },
}

/// A garment as named on the command line or in a job file.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum GarmentSpec {
    /// A built-in kind in a fit (`trousers`, `t-shirt:loose`; the fit defaults to regular).
    Kind(GarmentKind, Fit),
    Obj(PathBuf),
}

impl GarmentSpec {
    /// A kind name with an optional `:fit` (skin, fitted, regular, loose), or a path ending in `.obj`.
    pub fn parse(spec: &str) -> Result<GarmentSpec, GarmentError> {
        let (kind, fit) = spec.split_once(':').unwrap_or((spec, "regular"));
        if let Some(k) = GarmentKind::parse(kind) {
            let fit = Fit::parse(fit).ok_or_else(|| GarmentError::Fit {
                spec: spec.into(),
                fit: fit.into(),
            })?;
            return Ok(GarmentSpec::Kind(k, fit));
        }
        if spec.to_ascii_lowercase().ends_with(".obj") {
            return Ok(GarmentSpec::Obj(PathBuf::from(spec)));
        }
        Err(GarmentError::Unknown { spec: spec.into() })
    }

    /// A short name for output files: the kind (`-fit` but for regular), or the OBJ's stem.
    pub fn name(&self) -> String {
        match self {
            GarmentSpec::Kind(k, fit) => template::name(*k, *fit),
            GarmentSpec::Obj(p) => p
                .file_stem()
                .map_or_else(|| "garment".into(), |s| s.to_string_lossy().into_owned()),
        }
    }
}

impl std::fmt::Display for GarmentSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GarmentSpec::Kind(k, Fit::Regular) => f.write_str(k.name()),
            GarmentSpec::Kind(k, fit) => write!(f, "{}:{}", k.name(), fit.name()),
            GarmentSpec::Obj(p) => write!(f, "{}", p.display()),
        }
    }
}

/// The atlases made once from the default body (`drape uv atlas`), embedded like the body itself.
static BODY_ATLAS: &[u8] = include_bytes!("../../samples/atlas/body.uvatlas");
static SKIRT_ATLAS: &[u8] = include_bytes!("../../samples/atlas/skirt.uvatlas");

/// A body asset that could not be made: the skirt topology (the body lacks a joint it is cut by) or
/// a topology's UV atlas. Kept with the asset's cache, so shared by every sequence that asks.
#[derive(Debug, Clone, thiserror::Error)]
pub enum AssetError {
    #[error("the skirt topology: {0}")]
    Skirt(Arc<drape_body::garment::parts::MissingJoint>),
    #[error("the UV atlas of the {0:?} topology: {1}")]
    Atlas(TopologyKind, Arc<drape_body::uv::atlas::AtlasError>),
}

/// One topology of the body with its UV atlas (made on first use: baseline runs never need it).
pub struct TopologyAtlas {
    pub topology: Topology,
    atlas: OnceLock<Result<UvAtlas, AssetError>>,
}

impl TopologyAtlas {
    pub fn new(topology: Topology) -> TopologyAtlas {
        TopologyAtlas {
            topology,
            atlas: OnceLock::new(),
        }
    }

    /// The atlas: the shipped one when `model` is the default body it was made from, else built now.
    pub fn atlas(&self, model: &BodyModel) -> Result<&UvAtlas, AssetError> {
        self.atlas
            .get_or_init(|| {
                let shipped = match self.topology.kind {
                    TopologyKind::Body => BODY_ATLAS,
                    TopologyKind::Skirt => SKIRT_ATLAS,
                };
                let fits = |a: &UvAtlas| {
                    model.name == DEFAULT_BODY_NAME
                        && a.topology == self.topology.kind
                        && a.uv[0].len() == self.topology.rest.len()
                        && a.face_half.len() == self.topology.faces.len()
                };
                match UvAtlas::from_bytes(shipped) {
                    Some(a) if fits(&a) => Ok(a),
                    _ => UvAtlas::try_build(model, &self.topology)
                        .map_err(|e| AssetError::Atlas(self.topology.kind, Arc::new(e))),
                }
            })
            .as_ref()
            .map_err(Clone::clone)
    }
}

/// The name of the default (MakeHuman) body the shipped atlases belong to.
pub const DEFAULT_BODY_NAME: &str = "makehuman-cmu_mb";

/// A body model with its topologies and atlases, each made on first use (building
/// an atlas for a body other than the default takes about half a second) and shared by every sequence.
pub struct BodyAssets {
    pub model: BodyModel,
    body: OnceLock<Result<Arc<TopologyAtlas>, AssetError>>,
    skirt: OnceLock<Result<Arc<TopologyAtlas>, AssetError>>,
    body_uv: OnceLock<Option<CornerUv>>,
}

impl BodyAssets {
    pub fn new(model: BodyModel) -> BodyAssets {
        BodyAssets {
            model,
            body: OnceLock::new(),
            skirt: OnceLock::new(),
            body_uv: OnceLock::new(),
        }
    }

    /// The body mesh's texture coordinates: its atlas's front and back pieces packed into the unit
    /// square (`None` where the atlas cannot be made for this body).
    pub fn body_uv(&self) -> Option<&CornerUv> {
        self.body_uv
            .get_or_init(|| {
                let topo = self.topology(TopologyKind::Body).ok()?;
                let atlas = topo.atlas(&self.model).ok()?;
                let n = topo.topology.rest.len() as u32;
                let f = topo.topology.faces.len() as u32;
                Some(texture::atlas_layout(
                    atlas,
                    &(0..n).collect::<Vec<_>>(),
                    &topo.topology.faces,
                    &(0..f).collect::<Vec<_>>(),
                    Some(&topo.topology.rest),
                ))
            })
            .as_ref()
    }

    /// The texturing layout of a garment without UVs of its own (a built-in one, a mesh without
    /// `vt`): its front and back pieces of its topology's atlas (`None` where no atlas can be made).
    pub fn garment_uv(&self, g: &Garment) -> Option<CornerUv> {
        self.atlas_uv(&*self.topology(g.topology).ok()?, g)
    }

    fn atlas_uv(&self, topo: &TopologyAtlas, g: &Garment) -> Option<CornerUv> {
        let atlas = topo.atlas(&self.model).ok()?;
        Some(texture::atlas_layout(
            atlas,
            &g.vertices,
            &g.faces,
            &g.topology_faces,
            Some(&g.rest),
        ))
    }

    /// The topology of `kind` (with its atlas, made when first asked for).
    pub fn topology(&self, kind: TopologyKind) -> Result<Arc<TopologyAtlas>, AssetError> {
        let cell = match kind {
            TopologyKind::Body => &self.body,
            TopologyKind::Skirt => &self.skirt,
        };
        cell.get_or_init(|| {
            let topology = match kind {
                TopologyKind::Body => Topology::body(&self.model),
                TopologyKind::Skirt => {
                    garment::skirt::skirt_topology(&self.model).map_err(|e| AssetError::Skirt(Arc::new(e)))?
                }
            };
            Ok(Arc::new(TopologyAtlas::new(topology)))
        })
        .clone()
    }

    /// Put `spec` on the body: the garment, its topology with the atlas, and for a raw OBJ the
    /// registration report (mean, max error in metres).
    pub fn garment(&self, spec: &GarmentSpec) -> Result<LoadedGarment, GarmentError> {
        let make = |message: String| GarmentError::Make {
            spec: spec.to_string(),
            message,
        };
        match spec {
            GarmentSpec::Kind(kind, fit) => {
                let topo = self.topology(kind.topology()).map_err(|e| make(e.to_string()))?;
                let params = GarmentParams::for_fit(*kind, *fit);
                let g = template::make(&self.model, &topo.topology, *kind, &params, &[])
                    .map_err(|e| make(e.to_string()))?;
                Ok(LoadedGarment {
                    uv: self.atlas_uv(&topo, &g),
                    garment: g,
                    topology: topo,
                    registration: None,
                })
            }
            GarmentSpec::Obj(path) => self.garment_obj(path),
        }
    }

    fn garment_obj(&self, path: &Path) -> Result<LoadedGarment, GarmentError> {
        let load = |message: String| GarmentError::Load {
            path: path.into(),
            message,
        };
        if !path.is_file() {
            return Err(load("no such file".into()));
        }
        if file::mask_path(path).is_file() {
            // Registered already (`drape garment make|register`): rest positions + mask.
            let m = file::read_mask(path).map_err(|e| load(e.to_string()))?;
            let topo = self.topology(m.topology).map_err(|e| load(e.to_string()))?;
            // Its own UVs where the OBJ has them for every face (`garment register` keeps a raw
            // mesh's), else the atlas layout.
            let (g, own) = file::read_with_uv(path, &topo.topology).map_err(|e| load(e.to_string()))?;
            return Ok(LoadedGarment {
                uv: own.or_else(|| self.atlas_uv(&topo, &g)),
                garment: g,
                topology: topo,
                registration: None,
            });
        }
        // A raw OBJ: register it on the topology its shape asks for (the skirt rule of the paper).
        check_unfitted(path)?;
        let obj = mesh::read_obj_mesh(path).map_err(|e| load(e.to_string()))?;
        let (verts, faces) = (&obj.vertices, &obj.faces);
        let joints = self.model.joints(&[]);
        let l = Landmarks::new(&self.model, &joints).map_err(|e| load(e.to_string()))?;
        let skirt_like = garment::is_skirt_like(
            verts,
            faces,
            garment::crotch_height(&self.model),
            l.ankle[0].y.max(l.ankle[1].y),
        );
        let kind = if skirt_like {
            TopologyKind::Skirt
        } else {
            TopologyKind::Body
        };
        let topo = self.topology(kind).map_err(|e| load(e.to_string()))?;
        let name = GarmentSpec::Obj(path.into()).name();
        let r = register::register(
            &name,
            verts,
            faces,
            &topo.topology,
            &register::RegisterOptions::default(),
        )
        .map_err(|e| match e {
            register::RegisterError::DoesNotFit { .. } | register::RegisterError::OffBody { .. } => load(format!(
                "{e}; if it was made on another body, pose or size, fit it first: `drape garment fit {} --out FITTED.obj` (or --fit-garment)",
                path.display()
            )),
            _ => load(e.to_string()),
        })?;
        let uv = match &obj.uv {
            // The mesh's own layout, carried onto the registered surface.
            Some(u) => Some(texture::transfer(verts, faces, u, &r.garment.rest, &r.garment.faces)),
            None => self.atlas_uv(&topo, &r.garment),
        };
        Ok(LoadedGarment {
            uv,
            garment: r.garment,
            topology: topo,
            registration: Some((r.error_mean, r.error_max)),
        })
    }
}

/// What a raw OBJ must be for `drape run` to register it as it is: metres and on the default body's
/// rest pose. Checked in milliseconds from its size and place (no body, no registration), so a mesh in
/// centimetres or far from the body is refused at once, pointing at `drape garment fit`.
pub fn check_unfitted(path: &Path) -> Result<(), GarmentError> {
    if !path.is_file() || file::mask_path(path).is_file() {
        return Ok(()); // missing: said by the loader; registered: nothing to check
    }
    let hint = format!(
        "fit it onto the body first: `drape garment fit {} --out FITTED.obj`, or add --fit-garment to fit it on the fly",
        path.display()
    );
    let load = |message: String| GarmentError::Load {
        path: path.into(),
        message,
    };
    let (verts, faces) = mesh::read_obj(path).map_err(|e| load(e.to_string()))?;
    // An empty or cut-short file is that, not a mesh of the wrong size ("0 units across").
    if faces.is_empty() {
        return Err(load(format!(
            "{} vertices and no triangles (an empty or truncated file?)",
            verts.len()
        )));
    }
    let e = garment::foreign::units::extent(&verts);
    if !garment::foreign::units::GARMENT_SIZE_M.contains(&e) {
        let guess = match garment::foreign::units::units(&verts, None) {
            Ok(u) => format!(" (in {} it would be {:.2} m)", u.name(), e * u.metres()),
            Err(_) => String::new(),
        };
        return Err(load(format!(
            "it is {e} units across, not a garment in metres (0.3-2.5 m){guess}; {hint}"
        )));
    }
    // On the default body (1.66 m tall, facing +Z, its feet at y = 0): most of it within 15 cm of the
    // body's bounding box.
    let (lo, hi) = (Vec3::new(-0.68, -0.15, -0.25), Vec3::new(0.68, 1.81, 0.48));
    let near = verts.iter().filter(|p| p.cmpge(lo).all() && p.cmple(hi).all()).count();
    if near * 2 < verts.len() {
        let c = verts.iter().sum::<Vec3>() / verts.len().max(1) as f32;
        return Err(load(format!(
            "it is not on the default body's rest pose (its centre is at {:.2}, {:.2}, {:.2} m; the body stands at the origin, 1.66 m tall, facing +Z); {hint}",
            c.x, c.y, c.z
        )));
    }
    Ok(())
}

/// A garment on the body, ready to drape.
pub struct LoadedGarment {
    pub garment: Garment,
    pub topology: Arc<TopologyAtlas>,
    /// Mean and max registration error in metres, for an OBJ registered on load.
    pub registration: Option<(f32, f32)>,
    /// Texture coordinates per face corner (the OBJ's own, carried through registration, or the atlas
    /// layout); `None` only where no atlas can be made.
    pub uv: Option<CornerUv>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_kinds_and_objs_and_refuse_the_rest() {
        assert_eq!(
            GarmentSpec::parse("dress").unwrap(),
            GarmentSpec::Kind(GarmentKind::Dress, Fit::Regular)
        );
        assert_eq!(
            GarmentSpec::parse("t-shirt:loose").unwrap(),
            GarmentSpec::Kind(GarmentKind::TShirt, Fit::Loose)
        );
        assert_eq!(GarmentSpec::parse("t-shirt:loose").unwrap().name(), "t-shirt-loose");
        assert_eq!(
            GarmentSpec::parse("t-shirt:loose").unwrap().to_string(),
            "t-shirt:loose"
        );
        let e = GarmentSpec::parse("trousers:baggy").unwrap_err().to_string();
        assert!(e.contains("`baggy`") && e.contains("loose"), "{e}");
        assert_eq!(
            GarmentSpec::parse("a/b/Coat.OBJ").unwrap(),
            GarmentSpec::Obj("a/b/Coat.OBJ".into())
        );
        assert_eq!(GarmentSpec::parse("a/b/Coat.OBJ").unwrap().name(), "Coat");
        let e = GarmentSpec::parse("poncho").unwrap_err().to_string();
        assert!(e.contains("poncho") && e.contains("t-shirt"), "{e}");
    }

    #[test]
    fn the_shipped_atlases_are_the_default_body_s() {
        let assets = BodyAssets::new(drape_body::default_body::default_body().unwrap());
        for kind in [TopologyKind::Body, TopologyKind::Skirt] {
            let t = assets.topology(kind).unwrap();
            let shipped = match kind {
                TopologyKind::Body => BODY_ATLAS,
                TopologyKind::Skirt => SKIRT_ATLAS,
            };
            // The atlas the stages use is the shipped one (bytes: its UVs hold NaN where a vertex is
            // in one half only), and it covers the topology.
            let a = t.atlas(&assets.model).unwrap();
            assert!(a.to_bytes() == shipped, "{kind:?}: not the shipped atlas");
            assert_eq!(a.face_half.len(), t.topology.faces.len());
            assert_eq!(a.uv[0].len(), t.topology.rest.len());
        }
    }

    #[test]
    fn a_missing_obj_is_named() {
        let assets = BodyAssets::new(drape_body::default_body::default_body().unwrap());
        let e = assets
            .garment(&GarmentSpec::Obj("/nonexistent/coat.obj".into()))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("/nonexistent/coat.obj") && e.contains("no such file"), "{e}");
    }
}
