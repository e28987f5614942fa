//! One run's settings (issue 16 §1): what `drape run`'s flags, `drape batch`'s job file and a farm
//! chunk all produce, checked in one place with one set of bounds, turned into the graph's options in
//! one place, and whose canonical serialised form is an item's fingerprint in the batch manifest (so
//! no field list is kept by hand: a setting added to [`DrapeSettings`] is in the fingerprint).
//!
//! Errors name the setting by its job-file key ([`ConfigError::field`]); the command line shows the
//! same error under the flag's name ([`ConfigError::flag`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::drape::GraphOptions;
use crate::garment::BodyAssets;
use crate::graph_file::{AfterSkin, GraphShape, default_after_skin};
use crate::pyramids::choose_models;
use crate::report::GivenThresholds;
use crate::sequence::{RunOptions, SequenceSpec};

/// The push-out is a collision margin (the simulator's cloth thickness is 4 mm); past this it moves
/// cloth rather than separating it (a kilometre gave cloth at 8,500 m/s²).
pub const MAX_PUSH_OUT_MM: f32 = 20.0;
/// Frames on one preview sheet: an 8 × 8 grid of thumbnails is the most a sheet shows legibly.
pub const MAX_PREVIEW_FRAMES: usize = 64;
/// Samples per motion × garment: each is a whole drape; more is a seed sweep for a batch of jobs.
pub const MAX_SAMPLES: usize = 1000;

/// How a model brings each level's prediction to the next resolution.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Upscale {
    /// The trained upscalers (the paper's).
    #[default]
    Learned,
    /// A deterministic push-pull fill of the background, then the same bilinear resize.
    Fill,
}

impl Upscale {
    fn is_learned(&self) -> bool {
        *self == Upscale::Learned
    }
}

/// Everything the bytes of a sequence's outputs depend on besides the sequence itself: the
/// fingerprint of a batch item is this and the item, serialised (keys sorted).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DrapeSettings {
    /// The skinned template without the network (the paper's baseline).
    pub baseline: bool,
    /// A trained checkpoint folder; `None` (without `baseline`): the shipped weights, if any.
    pub model: Option<PathBuf>,
    /// Run only the first N pyramid levels (detail control); `None`: all.
    pub levels: Option<usize>,
    /// Not serialised when learned (the default), so fingerprints of jobs that predate it hold.
    #[serde(default, skip_serializing_if = "Upscale::is_learned")]
    pub upscale: Upscale,
    /// Body model (.dbody or SMPL .npz); `None`: the embedded default body.
    pub body: Option<PathBuf>,
    /// Shape coefficients (empty: the mean shape).
    pub betas: Vec<f32>,
    /// Add the posed body to the caches.
    pub with_body: bool,
    /// USD value clips of this many frames; `None`: one layer.
    pub clip_frames: Option<usize>,
    /// Push garment vertices inside the body out (to `push_out_mm`, mm from the body).
    pub push_out: bool,
    pub push_out_mm: f32,
    /// Frames on each preview sheet.
    pub preview_frames: usize,
    /// A quality report is written (its file is an output; its thresholds only judge).
    pub report: bool,
    /// What runs after the skin stage (a graph file's post and process stages, in order). Not
    /// serialised when it is the default (post only), so earlier fingerprints hold; a process stage's
    /// command is in the fingerprint (its program's code is not).
    #[serde(default = "default_after_skin", skip_serializing_if = "is_default_after_skin")]
    pub after_skin: Vec<AfterSkin>,
}

fn is_default_after_skin(a: &[AfterSkin]) -> bool {
    a == default_after_skin().as_slice()
}

impl Default for DrapeSettings {
    fn default() -> Self {
        DrapeSettings {
            baseline: false,
            model: None,
            levels: None,
            upscale: Upscale::Learned,
            body: None,
            betas: Vec::new(),
            with_body: false,
            clip_frames: None,
            push_out: true,
            push_out_mm: 4.0,
            preview_frames: 8,
            report: false,
            after_skin: default_after_skin(),
        }
    }
}

/// A run: its sequences, what their bytes depend on, and what does not change them.
#[derive(Clone, Debug, PartialEq)]
pub struct RunConfig {
    pub sequences: Vec<SequenceSpec>,
    pub drape: DrapeSettings,
    /// Where the network runs: `cpu` or `gpu` (not in the fingerprint: the same drape either way).
    pub device: String,
    /// The quality verdict's thresholds (with `drape.report`).
    pub thresholds: GivenThresholds,
    /// Remove what killed runs left beside the outputs (off for a farm chunk, whose neighbours on
    /// other hosts are alive; see [`RunOptions::clean_temporaries`]).
    pub clean_temporaries: bool,
    /// Workers and capacities.
    pub graph: GraphShape,
}

/// A setting out of its bounds or inconsistent with another; `field` is its job-file key.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct ConfigError {
    pub field: &'static str,
    pub message: String,
}

impl ConfigError {
    pub fn new(field: &'static str, message: impl Into<String>) -> ConfigError {
        ConfigError {
            field,
            message: message.into(),
        }
    }

    /// The command-line flag that sets `field`.
    pub fn flag(&self) -> String {
        match self.field {
            "push_out" => "--no-push-out".into(),
            "formats" | "outputs" => "--out".into(),
            "motions" => "--motion".into(),
            "garments" => "--garment".into(),
            f => format!("--{}", f.replace('_', "-")),
        }
    }

    /// The error as the command line says it: `--push-out-mm: ...`.
    pub fn for_flags(&self) -> String {
        format!("{}: {}", self.flag(), self.message)
    }
}

/// `samples` drapes of each motion × garment: at least one, at most [`MAX_SAMPLES`], and one for the
/// baseline (deterministic: every sample would be the same drape).
pub fn check_samples(samples: usize, baseline: bool) -> Result<(), ConfigError> {
    if samples == 0 {
        return Err(ConfigError::new("samples", "must be at least 1"));
    }
    if samples > MAX_SAMPLES {
        return Err(ConfigError::new(
            "samples",
            format!("{samples} is more than {MAX_SAMPLES} drapes of one motion and garment"),
        ));
    }
    if baseline && samples > 1 {
        return Err(ConfigError::new(
            "samples",
            "the baseline is deterministic: every sample would be the same drape",
        ));
    }
    Ok(())
}

impl DrapeSettings {
    /// The bounds that need no file read (the betas' count against the body is checked by
    /// [`RunConfig::prepare`], which loads it).
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.baseline && self.model.is_some() {
            return Err(ConfigError::new(
                "model",
                "give either a model or the baseline, not both",
            ));
        }
        if self.levels == Some(0) {
            return Err(ConfigError::new("levels", "must be at least 1"));
        }
        if !(self.push_out_mm.is_finite() && (0.0..=MAX_PUSH_OUT_MM).contains(&self.push_out_mm)) {
            return Err(ConfigError::new(
                "push_out_mm",
                format!(
                    "{} mm is not a distance in [0, {MAX_PUSH_OUT_MM}] mm (a collision margin, the simulator's is 4 mm)",
                    self.push_out_mm
                ),
            ));
        }
        if !(1..=MAX_PREVIEW_FRAMES).contains(&self.preview_frames) {
            return Err(ConfigError::new(
                "preview_frames",
                format!("{} is not in 1..={MAX_PREVIEW_FRAMES}", self.preview_frames),
            ));
        }
        if self.clip_frames == Some(0) {
            return Err(ConfigError::new("clip_frames", "must be at least 1"));
        }
        if let Some(i) = self.betas.iter().position(|b| !b.is_finite()) {
            return Err(ConfigError::new(
                "betas",
                format!("coefficient {i} is {}, not a finite number", self.betas[i]),
            ));
        }
        Ok(())
    }

    /// The graph's options these settings give in a graph of `shape`.
    pub fn graph_options(&self, shape: &GraphShape) -> GraphOptions {
        GraphOptions {
            shape: shape.clone(),
            clip_frames: self.clip_frames,
            preview_frames: self.preview_frames,
            push_out: self.push_out.then_some(self.push_out_mm * 1e-3),
            recount_inside: self.report,
            after_skin: self.after_skin.clone(),
            chunk: None,
            tap: None,
        }
    }
}

/// A config made ready to build the graph: the body loaded, the models chosen.
pub struct Prepared {
    pub run: RunOptions,
    pub graph: GraphOptions,
    /// Why the run drapes the baseline although no baseline was asked for (no weights shipped), or
    /// which garments will.
    pub warning: Option<String>,
}

impl RunConfig {
    /// Every bound and consistency check that reads no file.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.drape.validate()?;
        crate::pyramids::backend_named(&self.device).map_err(|e| ConfigError::new("device", e.to_string()))?;
        for s in &self.sequences {
            if let Some(r) = &s.rate {
                r.check()
                    .map_err(|e| ConfigError::new("fps", format!("{}: {e}", s.motion.display())))?;
            }
        }
        Ok(())
    }

    /// Validated, the body loaded and the shape checked against it, the models opened.
    pub fn prepare(&self) -> Result<Prepared, ConfigError> {
        self.validate()?;
        let d = &self.drape;
        let body = crate::body::default_body::load_body(d.body.as_deref())
            .map_err(|e| ConfigError::new("body", e.to_string()))?;
        body.check_betas(&d.betas)
            .map_err(|e| ConfigError::new("betas", e.to_string()))?;
        let (model, warning) = choose_models(d.baseline, d.model.as_deref(), &self.device, d.upscale == Upscale::Fill)
            .map_err(|e| ConfigError::new("model", e.to_string()))?;
        Ok(Prepared {
            run: RunOptions {
                assets: Arc::new(BodyAssets::new(body)),
                betas: d.betas.clone(),
                model,
                levels: d.levels,
                with_body: d.with_body,
                clean_temporaries: self.clean_temporaries,
            },
            graph: d.graph_options(&self.graph),
            warning,
        })
    }

    /// Insert a stage of your own after the stage named `after`: `skin`, `post` or a stage after
    /// skin (a graph file's process stage, another custom one).
    pub fn insert_after(&mut self, after: &str, stage: crate::custom::CustomStage) -> Result<(), ConfigError> {
        let stages = &mut self.drape.after_skin;
        let taken = ["read", "pose", "encode", "skin", "metrics", "cache", "preview", "tap"];
        if taken.contains(&stage.name.as_str())
            || stage.name.starts_with("level")
            || stages.iter().any(|s| s.name() == stage.name)
        {
            return Err(ConfigError::new(
                "stages",
                format!("the stage name `{}` is taken", stage.name),
            ));
        }
        let at = match after {
            "skin" => 0,
            name => match stages.iter().position(|s| s.name() == name) {
                Some(i) => i + 1,
                None => {
                    let names: Vec<&str> = std::iter::once("skin").chain(stages.iter().map(|s| s.name())).collect();
                    return Err(ConfigError::new(
                        "stages",
                        format!(
                            "no stage `{after}` to insert after (a custom stage goes after one of: {})",
                            names.join(", ")
                        ),
                    ));
                }
            },
        };
        stages.insert(at, AfterSkin::Custom(stage));
        Ok(())
    }

    /// The fingerprint of `item`'s outputs: FNV-1a 64 of the drape version, the item and the
    /// settings, serialised as JSON with sorted keys.
    pub fn fingerprint(&self, item: &SequenceSpec) -> String {
        let mut v = serde_json::to_value(&self.drape).expect("settings serialise");
        let o = v.as_object_mut().expect("settings are a map");
        o.insert("drape".into(), env!("CARGO_PKG_VERSION").into());
        o.insert("item".into(), serde_json::to_value(item).expect("items serialise"));
        format!(
            "{:016x}",
            crate::batch::fnv1a(v.to_string().as_bytes(), crate::batch::FNV_OFFSET)
        )
    }
}

/// `p` resolved against `base` unless absolute.
pub(crate) fn relative_to(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() { p.to_path_buf() } else { base.join(p) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_bound_names_its_field_and_flag() {
        let bad = |f: fn(&mut DrapeSettings), field: &str, flag: &str| {
            let mut d = DrapeSettings::default();
            f(&mut d);
            let e = d.validate().unwrap_err();
            assert_eq!((e.field, e.flag().as_str()), (field, flag), "{e}");
        };
        assert!(DrapeSettings::default().validate().is_ok());
        bad(|d| d.levels = Some(0), "levels", "--levels");
        bad(|d| d.push_out_mm = -3.0, "push_out_mm", "--push-out-mm");
        bad(|d| d.push_out_mm = 1e6, "push_out_mm", "--push-out-mm");
        bad(|d| d.push_out_mm = f32::NAN, "push_out_mm", "--push-out-mm");
        bad(|d| d.preview_frames = 0, "preview_frames", "--preview-frames");
        bad(|d| d.preview_frames = 1_000_000, "preview_frames", "--preview-frames");
        bad(|d| d.clip_frames = Some(0), "clip_frames", "--clip-frames");
        bad(|d| d.betas = vec![0.5, f32::NAN], "betas", "--betas");
        bad(
            |d| {
                d.baseline = true;
                d.model = Some("m".into())
            },
            "model",
            "--model",
        );
        // The edges of the ranges are inside.
        let mut d = DrapeSettings {
            push_out_mm: MAX_PUSH_OUT_MM,
            preview_frames: MAX_PREVIEW_FRAMES,
            ..DrapeSettings::default()
        };
        assert!(d.validate().is_ok());
        d.push_out_mm = 0.0;
        d.preview_frames = 1;
        assert!(d.validate().is_ok());
        assert!(check_samples(1, true).is_ok() && check_samples(MAX_SAMPLES, false).is_ok());
        for (n, baseline) in [(0, false), (MAX_SAMPLES + 1, false), (2, true)] {
            assert_eq!(check_samples(n, baseline).unwrap_err().flag(), "--samples");
        }
    }

    #[test]
    fn the_fingerprint_follows_every_setting_but_the_device_and_thresholds() {
        let item: SequenceSpec = serde_json::from_value(serde_json::json!({
            "name": "walk_t-shirt", "motion": "walk.txt", "garment": "t-shirt", "seed": 0,
            "outputs": ["out/walk_t-shirt.usdc"],
        }))
        .unwrap();
        let base = RunConfig {
            sequences: vec![item.clone()],
            drape: DrapeSettings::default(),
            device: "cpu".into(),
            thresholds: GivenThresholds::default(),
            clean_temporaries: true,
            graph: GraphShape::default(),
        };
        let fp = base.fingerprint(&item);
        let changed = |f: fn(&mut RunConfig)| {
            let mut c = base.clone();
            f(&mut c);
            c.fingerprint(&item)
        };
        for f in [
            (|c: &mut RunConfig| c.drape.baseline = true) as fn(&mut RunConfig),
            |c| c.drape.model = Some("m".into()),
            |c| c.drape.levels = Some(2),
            |c| c.drape.upscale = Upscale::Fill,
            |c| c.drape.body = Some("b.dbody".into()),
            |c| c.drape.betas = vec![0.5],
            |c| c.drape.with_body = true,
            |c| c.drape.clip_frames = Some(10),
            |c| c.drape.push_out = false,
            |c| c.drape.push_out_mm = 2.0,
            |c| c.drape.preview_frames = 4,
            |c| c.drape.report = true,
        ] {
            assert_ne!(changed(f), fp);
        }
        assert_eq!(changed(|c| c.device = "gpu".into()), fp);
        assert_eq!(changed(|c| c.clean_temporaries = false), fp);
        assert_eq!(
            changed(|c| c.graph.pose_workers = 5),
            fp,
            "workers change the speed only"
        );
        let plugin = |c: &mut RunConfig| {
            c.drape.after_skin.insert(
                0,
                AfterSkin::Process(crate::plugin::ProcessSpec {
                    name: "smooth".into(),
                    command: vec!["python3".into(), "smooth.py".into()],
                    workers: 1,
                    timeout_s: 30.0,
                    dir: "/g".into(),
                }),
            )
        };
        assert_ne!(changed(plugin), fp, "a process stage changes the bytes");
        let mut other = item.clone();
        other.seed = 1;
        assert_ne!(base.fingerprint(&other), fp);
    }
}
