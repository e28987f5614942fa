//! Backend choice. The embedded default is burn's Flex CPU backend (pure Rust, SIMD + rayon), chosen
//! by measurement on these networks (notes/model-perf.md); NdArray stays selectable for comparison;
//! burn-wgpu (the WGSL path) is behind the `wgpu` cargo feature.

use std::fmt;
use std::str::FromStr;

use burn::prelude::Device;

use crate::error::ModelError;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BackendKind {
    /// burn-flex on the CPU (default).
    #[default]
    Flex,
    /// burn-ndarray on the CPU (deprecated upstream; kept for measurements).
    NdArray,
    /// burn-wgpu (`--device gpu`; needs the `wgpu` feature).
    Wgpu,
}

impl BackendKind {
    /// Every backend this build can run.
    pub fn built() -> Vec<BackendKind> {
        let mut v = vec![BackendKind::Flex, BackendKind::NdArray];
        if cfg!(feature = "wgpu") {
            v.push(BackendKind::Wgpu);
        }
        v
    }

    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Flex => "flex",
            BackendKind::NdArray => "ndarray",
            BackendKind::Wgpu => "wgpu",
        }
    }

    /// The device of this backend, or an error naming the missing feature.
    pub fn device(self) -> Result<Device, ModelError> {
        match self {
            BackendKind::Flex => Ok(Device::flex()),
            #[allow(deprecated)]
            BackendKind::NdArray => Ok(Device::ndarray()),
            BackendKind::Wgpu => wgpu_device(),
        }
    }
}

#[cfg(feature = "wgpu")]
fn wgpu_device() -> Result<Device, ModelError> {
    Ok(Device::wgpu(burn::tensor::DeviceKind::default()))
}

#[cfg(not(feature = "wgpu"))]
fn wgpu_device() -> Result<Device, ModelError> {
    Err(ModelError::Device {
        name: "gpu".into(),
        message: "this build has no GPU backend; rebuild with `--features drape-model/wgpu`".into(),
    })
}

impl fmt::Display for BackendKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for BackendKind {
    type Err = ModelError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "cpu" | "flex" => Ok(BackendKind::Flex),
            "ndarray" => Ok(BackendKind::NdArray),
            "gpu" | "wgpu" => Ok(BackendKind::Wgpu),
            other => Err(ModelError::Device {
                name: other.into(),
                message: "unknown device; use cpu (flex), ndarray or gpu (wgpu)".into(),
            }),
        }
    }
}
