//! Parameter counts of every part of a config (`drape model info`), counted on the real modules
//! (BatchNorm running statistics are state, not parameters, and are left out).

use std::fmt;

use burn::module::Module;
use burn::prelude::Device;

use crate::config::PyramidConfig;

/// Which totals a part belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PartRole {
    /// A level's variational encoder (training and reconstruction only).
    LevelEncoder,
    /// A level's decoder or upscaler (sampling path).
    LevelSampling,
    /// A frozen condition encoder (sampling path).
    Condition,
    /// VAE_norm's encoder (training only).
    VaeNormEncoder,
    /// VAE_norm's decoder (sampling path when normals are generated).
    VaeNormDecoder,
    /// A condition autoencoder's decoder (pretraining only).
    ConditionDecoder,
}

#[derive(Clone, Debug)]
pub struct PartCount {
    pub name: String,
    pub params: usize,
    pub role: PartRole,
}

#[derive(Clone, Debug)]
pub struct ModelInfo {
    pub config: String,
    pub parts: Vec<PartCount>,
}

impl ModelInfo {
    /// Builds the modules of `config` (lazily initialised: no weights are drawn) and counts them.
    pub fn of(config: &PyramidConfig) -> Self {
        let device = Device::flex();
        let mut parts = Vec::new();
        let mut push = |name: String, params: usize, role: PartRole| parts.push(PartCount { name, params, role });
        for (i, l) in config.levels.iter().enumerate() {
            let [h, w] = l.resolution;
            push(
                format!("level {i} ({h}x{w}) VAE encoder"),
                l.encoder.init(&device).num_params(),
                PartRole::LevelEncoder,
            );
            push(
                format!("level {i} ({h}x{w}) decoder"),
                l.decoder.init(&device).num_params(),
                PartRole::LevelSampling,
            );
            if let Some(u) = &l.upscaler {
                let u = u.init(&device);
                let params = u.num_params() - u.running_stat_count();
                push(format!("level {i} ({h}x{w}) upscaler"), params, PartRole::LevelSampling);
            }
        }
        let c = &config.conditions;
        for (name, cc) in [("template", &c.template), ("body", &c.body), ("normals", &c.normals)] {
            let ae = cc.init_autoencoder(&device);
            push(
                format!("condition encoder: {name}"),
                ae.encoder.num_params(),
                PartRole::Condition,
            );
            push(
                format!("condition AE decoder: {name}"),
                ae.decoder.num_params(),
                PartRole::ConditionDecoder,
            );
        }
        let v = config.vae_norm.init(&device);
        push(
            "VAE_norm encoder".into(),
            v.encoder.num_params(),
            PartRole::VaeNormEncoder,
        );
        push(
            "VAE_norm decoder".into(),
            v.decoder.num_params(),
            PartRole::VaeNormDecoder,
        );
        Self {
            config: config.name.clone(),
            parts,
        }
    }

    fn sum(&self, roles: &[PartRole]) -> usize {
        self.parts
            .iter()
            .filter(|p| roles.contains(&p.role))
            .map(|p| p.params)
            .sum()
    }

    /// The paper's count: levels (encoders, decoders, upscalers) and condition encoders.
    pub fn pyramid_total(&self) -> usize {
        self.sum(&[PartRole::LevelEncoder, PartRole::LevelSampling, PartRole::Condition])
    }

    /// The paper's count without the levels' VAE encoders.
    pub fn without_vae_encoders(&self) -> usize {
        self.sum(&[PartRole::LevelSampling, PartRole::Condition])
    }

    pub fn vae_norm_total(&self) -> usize {
        self.sum(&[PartRole::VaeNormEncoder, PartRole::VaeNormDecoder])
    }

    /// Everything inference runs when it generates the normals too.
    pub fn sampling_path(&self) -> usize {
        self.sum(&[PartRole::LevelSampling, PartRole::Condition, PartRole::VaeNormDecoder])
    }

    pub fn condition_decoders(&self) -> usize {
        self.sum(&[PartRole::ConditionDecoder])
    }

    pub fn part(&self, name: &str) -> Option<usize> {
        self.parts.iter().find(|p| p.name == name).map(|p| p.params)
    }
}

fn millions(n: usize) -> String {
    format!("{:>8.3}M", n as f64 / 1e6)
}

impl fmt::Display for ModelInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "config `{}`: parameters per part", self.config)?;
        writeln!(f, "{:<44} {:>12} {:>10}", "part", "params", "")?;
        for p in &self.parts {
            writeln!(f, "{:<44} {:>12} {}", p.name, p.params, millions(p.params))?;
        }
        writeln!(f, "{}", "-".repeat(68))?;
        let rows = [
            ("pyramid total (levels + condition encoders)", self.pyramid_total()),
            ("  without the levels' VAE encoders", self.without_vae_encoders()),
            ("VAE_norm (encoder + decoder)", self.vae_norm_total()),
            ("sampling path (incl. VAE_norm decoder)", self.sampling_path()),
            ("condition AE decoders (pretraining only)", self.condition_decoders()),
        ];
        for (name, n) in rows {
            writeln!(f, "{:<44} {:>12} {}", name, n, millions(n))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The per-part numbers of the issue (an independent implementation of DESIGN.md §2), exact.
    #[test]
    fn paper_counts_match_the_independent_implementation() {
        let info = ModelInfo::of(&PyramidConfig::paper());
        let get = |n: &str| info.part(n).unwrap_or_else(|| panic!("no part {n}"));
        // decoders 5.33/6.89/3.95/3.58M, VAE encoders 2.89/4.22/3.67/3.31M, upscalers 0.40/1.10/1.10M
        assert_eq!(get("level 0 (64x32) decoder"), 5_328_591);
        assert_eq!(get("level 1 (128x64) decoder"), 6_888_911);
        assert_eq!(get("level 2 (256x128) decoder"), 3_953_487);
        assert_eq!(get("level 3 (512x256) decoder"), 3_580_863);
        assert_eq!(get("level 0 (64x32) VAE encoder"), 2_884_928);
        assert_eq!(get("level 1 (128x64) VAE encoder"), 4_217_792);
        assert_eq!(get("level 2 (256x128) VAE encoder"), 3_667_776);
        assert_eq!(get("level 3 (512x256) VAE encoder"), 3_307_920);
        assert_eq!(get("level 0 (64x32) upscaler"), 396_291);
        assert_eq!(get("level 1 (128x64) upscaler"), 1_098_243);
        assert_eq!(get("level 2 (256x128) upscaler"), 1_098_243);
        // condition encoders 0.40 + 1.71 + 1.87M
        assert_eq!(get("condition encoder: template"), 394_872);
        assert_eq!(get("condition encoder: body"), 1_704_944);
        assert_eq!(get("condition encoder: normals"), 1_866_944);
        // Totals: 40.39M and 26.31M.
        assert_eq!(info.pyramid_total(), 40_389_805);
        assert_eq!(info.without_vae_encoders(), 26_311_389);
        assert!((info.pyramid_total() as f64 / 1e6 - 40.39).abs() < 0.005);
        assert!((info.without_vae_encoders() as f64 / 1e6 - 26.31).abs() < 0.005);
    }

    #[test]
    fn small_is_much_smaller() {
        let info = ModelInfo::of(&PyramidConfig::small());
        assert!(info.pyramid_total() < 2_000_000, "{}", info.pyramid_total());
        assert!(info.to_string().contains("pyramid total"));
    }
}
