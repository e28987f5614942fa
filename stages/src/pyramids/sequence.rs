//! What one sequence keeps of the models: its template and mask images at each model's resolution,
//! and its latents.

use drape_body::garment::{Garment, SkinBinding, TopologyKind};
use drape_body::uv::RasterPlan;
use drape_body::uv::atlas::{HEIGHT, WIDTH};
use drape_body::uv::encode::whole_topology;
use drape_model::burn::prelude::Tensor;

use super::{ModelSet, at_resolution, channel_first};
use crate::garment::{AssetError, BodyAssets, TopologyAtlas};

/// Why a sequence cannot be draped with the run's models.
#[derive(Debug, thiserror::Error)]
pub enum SequenceModelError {
    #[error("model {}: no {} model for this garment (it drapes on the {} topology)", dir.display(), if *kind == TopologyKind::Skirt { "skirt" } else { "non-skirt" }, kind.name())]
    NoModel {
        dir: std::path::PathBuf,
        kind: TopologyKind,
    },
    #[error("model {}: atlas {}x{} is not the {HEIGHT}x{WIDTH} atlas scaled down by a power of two", dir.display(), atlas[0], atlas[1])]
    Atlas { dir: std::path::PathBuf, atlas: [usize; 2] },
    /// `--levels N` beyond the model's levels (it ran the model's own quietly before).
    #[error("levels: {asked} asked for (--levels, or `levels` in a job file), but the model {} has {has}", dir.display())]
    Levels {
        dir: std::path::PathBuf,
        asked: usize,
        has: usize,
    },
    #[error(transparent)]
    Asset(#[from] AssetError),
    /// The backend could not hand back a latent it drew.
    #[error("latent: {0}")]
    Latent(String),
}

/// What a sequence keeps for model mode: computed once, shared by every frame.
pub struct SequenceModel {
    /// Atlas resolution of the model `[H, W]`.
    pub atlas: [usize; 2],
    /// Template garment xyz `[3, H, W]` (channel-first), masked.
    pub template: Vec<f32>,
    /// Garment mask `[H, W]`.
    pub mask: Vec<f32>,
    /// The whole-topology pseudo-garment the body image covers, its binding and plan at 512×256.
    pub body_garment: Garment,
    pub body_binding: SkinBinding,
    pub body_plan: RasterPlan,
    /// Reads the garment vertices back from a `[H, W]` UV image.
    pub garment_plan: RasterPlan,
    /// Per-level latents `[C, 8, 4]` and VAE_norm's `[Cv, 8, 4]`, fixed over the sequence.
    pub latents: Vec<(Vec<f32>, [usize; 4])>,
    pub vae_norm_latent: (Vec<f32>, [usize; 4]),
    /// The last level to run (0-based).
    pub last_level: usize,
}

impl SequenceModel {
    pub fn prepare(
        set: &ModelSet,
        assets: &BodyAssets,
        topo: &TopologyAtlas,
        g: &Garment,
        seed: u64,
        levels: Option<usize>,
    ) -> Result<SequenceModel, SequenceModelError> {
        let kind = topo.topology.kind;
        let (pyramid, config) = set.get(kind).ok_or_else(|| SequenceModelError::NoModel {
            dir: set.dir.clone(),
            kind,
        })?;
        let [h, w] = config.atlas;
        if !HEIGHT.is_multiple_of(h) || !WIDTH.is_multiple_of(w) || HEIGHT / h != WIDTH / w {
            return Err(SequenceModelError::Atlas {
                dir: set.dir.clone(),
                atlas: [h, w],
            });
        }
        let atlas = topo.atlas(&assets.model)?;
        let rest: Vec<f32> = g.rest.iter().flat_map(|p| p.to_array()).collect();
        let template = at_resolution(RasterPlan::new(atlas, g, HEIGHT, WIDTH).rasterize(&rest, 3), h, w);
        let body_garment = whole_topology(&topo.topology);
        let body_binding = topo.topology.binding.subset(&body_garment.vertices);
        let body_plan = RasterPlan::new(atlas, &body_garment, HEIGHT, WIDTH);
        let garment_plan = RasterPlan::new(atlas, g, h, w);
        let lat = pyramid.seeded_latents(1, seed, config.latent_hw(), &set.device);
        let flat = |t: &Tensor<4>| -> Result<(Vec<f32>, [usize; 4]), SequenceModelError> {
            let v = t
                .clone()
                .into_data()
                .try_to_vec::<f32>()
                .map_err(|e| SequenceModelError::Latent(format!("{e:?}")))?;
            Ok((v, t.dims()))
        };
        let latents = lat.levels.iter().map(flat).collect::<Result<Vec<_>, _>>()?;
        let vae_norm_latent = flat(&lat.vae_norm)?;
        let n = config.levels.len();
        if let Some(l) = levels.filter(|&l| l > n) {
            return Err(SequenceModelError::Levels {
                dir: set.dir.clone(),
                asked: l,
                has: n,
            });
        }
        let last_level = levels.map_or(n - 1, |l| l.clamp(1, n) - 1);
        Ok(SequenceModel {
            atlas: [h, w],
            mask: template.mask.clone(),
            template: channel_first(&template),
            body_garment,
            body_binding,
            body_plan,
            garment_plan,
            latents,
            vae_norm_latent,
            last_level,
        })
    }

    /// The body condition image `[3, H, W]` from the canonical posed body over the whole topology.
    pub fn body_image(&self, body_canonical: &[glam::Vec3]) -> Vec<f32> {
        let v: Vec<f32> = body_canonical.iter().flat_map(|p| p.to_array()).collect();
        let [h, w] = self.atlas;
        channel_first(&at_resolution(self.body_plan.rasterize(&v, 3), h, w))
    }
}
