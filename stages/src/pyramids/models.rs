//! Which trained pyramids a run drapes with: the shipped weights or a given folder, their cards, and
//! where they are looked for.

use std::path::{Path, PathBuf};

use drape_body::garment::{Garment, TopologyKind};
use drape_model::burn::prelude::Device;
use drape_model::{BackendKind, Pyramid, PyramidConfig, checkpoint};

use super::backend_named;

/// What a shipped checkpoint says of itself (`card.json` beside its `config.json`, written when it
/// is shipped): printed by `drape run` so a user sees which model draped and how well it measured.
#[derive(serde::Serialize, serde::Deserialize, Clone, Debug, PartialEq)]
pub struct ModelCard {
    /// The config's name and the training steps.
    pub config: String,
    pub steps: usize,
    /// The garments and motions it was trained on, and the held-out validation motions.
    pub garments: Vec<String>,
    pub val_motions: Vec<String>,
    /// `drape eval` on the validation motions: the model's V2V and the skinned template's (mm).
    pub val_v2v_mm: f64,
    pub baseline_v2v_mm: f64,
}

impl ModelCard {
    pub const FILE: &'static str = "card.json";

    fn read(dir: &Path) -> Option<ModelCard> {
        serde_json::from_str(&std::fs::read_to_string(dir.join(Self::FILE)).ok()?).ok()
    }
}

/// Pyramids by topology, loaded once per run.
pub struct ModelSet {
    pub dir: PathBuf,
    pub backend: BackendKind,
    pub device: Device,
    body: Option<(Pyramid, PyramidConfig)>,
    skirt: Option<(Pyramid, PyramidConfig)>,
    /// A garment whose topology has no model here drapes as the baseline instead of failing: set for
    /// the shipped weights, which a user did not choose (an explicit `--model` missing the topology
    /// is an error).
    pub baseline_when_missing: bool,
    /// The cards of the body and skirt checkpoints, where they have one.
    pub cards: [Option<ModelCard>; 2],
}

/// Where the trained weights ship: `samples/models/trained/` (with `body/` and `skirt/` inside).
pub const DEFAULT_MODEL_DIR: &str = "samples/models/trained";

/// The environment variable naming the shipped weights' folder for an installed drape.
pub const MODEL_DIR_ENV: &str = "DRAPE_MODEL_DIR";

/// The shipped weights, wherever drape runs from: `$DRAPE_MODEL_DIR`, else [`DEFAULT_MODEL_DIR`]
/// under the working folder, under a folder above the executable (the repository's
/// `target/release/drape`, or `PREFIX/bin/drape` beside `PREFIX/samples/`), or under the source tree
/// it was built from. (It was only the working folder: `drape run` from anywhere else silently
/// draped the baseline.) The places looked in come back too, for the warning when none has them.
pub fn shipped_model_dir() -> (Option<PathBuf>, Vec<PathBuf>) {
    if let Some(d) = std::env::var_os(MODEL_DIR_ENV) {
        let d = PathBuf::from(d);
        return (d.is_dir().then(|| d.clone()), vec![d]);
    }
    let mut looked = vec![PathBuf::from(DEFAULT_MODEL_DIR)];
    if let Ok(exe) = std::env::current_exe().and_then(std::fs::canonicalize) {
        looked.extend(exe.ancestors().skip(1).map(|a| a.join(DEFAULT_MODEL_DIR)));
    }
    looked.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(DEFAULT_MODEL_DIR));
    let found = looked.iter().find(|d| d.is_dir()).cloned();
    (found, looked)
}

/// Why the models of a run could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum ModelSetError {
    #[error(transparent)]
    Device(#[from] super::UnknownDevice),
    /// The backend's device could not be made, or a checkpoint not read.
    #[error(transparent)]
    Model(#[from] drape_model::ModelError),
    #[error("model {}: no checkpoint (expected config.json there, or body/ and skirt/ checkpoints)", dir.display())]
    NoCheckpoint { dir: PathBuf },
    #[error(
        "model {}: it reads {found} motion cues per frame of definition version {version}, this build makes {} of version {}",
        dir.display(),
        drape_body::motion_cues::CUES,
        drape_body::motion_cues::CUES_VERSION
    )]
    MotionCues { dir: PathBuf, found: usize, version: u32 },
}

impl ModelSet {
    /// `dir` holds either one checkpoint (`config.json` + parts: used for the garment's topology,
    /// whichever it is) or `body/` and `skirt/` checkpoints, the non-skirt and the skirt model.
    pub fn open(dir: &Path, backend: BackendKind) -> Result<ModelSet, ModelSetError> {
        let device = backend.device()?;
        let open = |d: &Path| -> Result<_, ModelSetError> {
            let (pyramid, config) = checkpoint::open_pyramid(d, &device)?;
            match config.motion {
                Some(m)
                    if m.cues != drape_body::motion_cues::CUES
                        || m.version != drape_body::motion_cues::CUES_VERSION =>
                {
                    Err(ModelSetError::MotionCues {
                        dir: d.into(),
                        found: m.cues,
                        version: m.version,
                    })
                }
                _ => Ok((pyramid, config)),
            }
        };
        let single = dir.join("config.json").is_file();
        let cards = if single {
            [ModelCard::read(dir), ModelCard::read(dir)]
        } else {
            [ModelCard::read(&dir.join("body")), ModelCard::read(&dir.join("skirt"))]
        };
        let (body, skirt) = if single {
            let p = open(dir)?;
            let q = open(dir)?;
            (Some(p), Some(q))
        } else {
            let sub = |name: &str| {
                let d = dir.join(name);
                d.join("config.json").is_file().then(|| open(&d)).transpose()
            };
            (sub("body")?, sub("skirt")?)
        };
        if body.is_none() && skirt.is_none() {
            return Err(ModelSetError::NoCheckpoint { dir: dir.into() });
        }
        Ok(ModelSet {
            dir: dir.into(),
            backend,
            device,
            body,
            skirt,
            baseline_when_missing: false,
            cards,
        })
    }

    /// Every model's learned upscalers replaced by the deterministic push-pull fill
    /// (`--upscale fill`; `Pyramid::use_fill_upscaling`).
    pub fn use_fill_upscaling(&mut self) {
        for (p, _) in self.body.iter_mut().chain(self.skirt.iter_mut()) {
            p.use_fill_upscaling();
        }
    }

    /// One line on the model used for `kind`: its folder, config and, from its card, training and
    /// validation figures.
    pub fn describe(&self, kind: TopologyKind) -> String {
        let sub = match (self.dir.join("config.json").is_file(), kind) {
            (true, _) => self.dir.clone(),
            (false, TopologyKind::Body) => self.dir.join("body"),
            (false, TopologyKind::Skirt) => self.dir.join("skirt"),
        };
        match (self.get(kind), &self.cards[kind as usize]) {
            (None, _) => format!("no {} model in {}", kind.name(), self.dir.display()),
            (Some((_, c)), None) => format!("model {} ({} config)", sub.display(), c.name),
            (Some(_), Some(card)) => format!(
                "model {} ({} config, {} steps on {}; validation V2V {:.1} mm against the skinned template's {:.1} mm on {})",
                sub.display(),
                card.config,
                card.steps,
                card.garments.join(", "),
                card.val_v2v_mm,
                card.baseline_v2v_mm,
                card.val_motions.join(", ")
            ),
        }
    }

    /// Why the shipped weights drape `garment` as the baseline, if they do: no model for its
    /// topology, or one whose card does not list it (validated on other garments only; a user's
    /// garment is not one the card can vouch for). A set the user chose (`--model`) drapes every
    /// garment it has a topology for, and says nothing here.
    pub fn shipped_skips(&self, garment: &Garment) -> Option<String> {
        if !self.baseline_when_missing {
            return None;
        }
        let kind = garment.topology;
        if self.get(kind).is_none() {
            return Some(format!("the shipped weights have no {} model", kind.name()));
        }
        let card = self.cards[kind as usize].as_ref()?;
        // A built-in garment in the fit the card names (`trousers` is the regular fit; a
        // `trousers-loose` was not trained on).
        if garment.kind.is_some() && card.garments.contains(&garment.name) {
            return None;
        }
        Some(format!(
            "the shipped model is validated for {} only (--model {} to use it anyway)",
            card.garments.join(", "),
            self.dir.display()
        ))
    }

    /// The pyramid for garments on `kind`.
    pub fn get(&self, kind: TopologyKind) -> Option<&(Pyramid, PyramidConfig)> {
        match kind {
            TopologyKind::Body => self.body.as_ref(),
            TopologyKind::Skirt => self.skirt.as_ref(),
        }
    }
}

/// The models a run drapes with: none for the baseline, the given folder, or the shipped weights in
/// [`DEFAULT_MODEL_DIR`] — and where none ship, the baseline with a warning (the second value).
/// `fill_upscaling`: the models' learned upscalers replaced by the push-pull fill.
pub fn choose_models(
    baseline: bool,
    model: Option<&Path>,
    device: &str,
    fill_upscaling: bool,
) -> Result<(Option<std::sync::Arc<ModelSet>>, Option<String>), ModelSetError> {
    let open = |dir: &Path, backend| {
        ModelSet::open(dir, backend).map(|mut m| {
            if fill_upscaling {
                m.use_fill_upscaling();
            }
            m
        })
    };
    let backend = backend_named(device)?;
    if baseline {
        return Ok((None, None));
    }
    let (shipped, looked) = match model {
        Some(_) => (None, Vec::new()),
        None => shipped_model_dir(),
    };
    let dir = match (model, shipped) {
        (Some(d), _) => d.to_path_buf(),
        (None, Some(shipped)) => {
            let mut set = open(&shipped, backend)?;
            set.baseline_when_missing = true;
            let missing: Vec<&str> = [(TopologyKind::Body, "non-skirt"), (TopologyKind::Skirt, "skirt")]
                .into_iter()
                .filter(|(k, _)| set.get(*k).is_none())
                .map(|(_, n)| n)
                .collect();
            let warning = (!missing.is_empty()).then(|| {
                format!(
                    "the shipped weights in {}/ have no {} model: those garments drape as the baseline",
                    shipped.display(),
                    missing.join(" or ")
                )
            });
            return Ok((Some(std::sync::Arc::new(set)), warning));
        }
        (None, None) if std::env::var_os(MODEL_DIR_ENV).is_some() => {
            return Ok((
                None,
                Some(format!(
                    "no model given and no trained weights in {MODEL_DIR_ENV} = {}; falling back to the baseline \
                     (the template skinned with the body, no network)",
                    looked[0].display()
                )),
            ));
        }
        (None, None) => {
            return Ok((
                None,
                Some(format!(
                    "no model given and no trained weights in {DEFAULT_MODEL_DIR}/ (looked under the working folder, \
                     the {} folders above the executable and the source tree; set {MODEL_DIR_ENV} to name them); \
                     falling back to the baseline (the template skinned with the body, no network)",
                    looked.len().saturating_sub(2)
                )),
            ));
        }
    };
    Ok((Some(std::sync::Arc::new(open(&dir, backend)?)), None))
}
