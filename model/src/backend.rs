//! Backend choice. The embedded default is burn's Flex CPU backend (pure Rust, SIMD + rayon), chosen
//! by measurement on these networks (notes/model-perf.md); burn-ndarray, for comparison only, is
//! behind the `ndarray` cargo feature and burn-wgpu (the WGSL path) behind `wgpu`.

use std::fmt;
use std::str::FromStr;

use burn::prelude::Device;

use crate::error::ModelError;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BackendKind {
    /// burn-flex on the CPU (default).
    #[default]
    Flex,
    /// burn-ndarray on the CPU (deprecated upstream; kept for measurements; needs the `ndarray` feature).
    NdArray,
    /// burn-wgpu (`--device gpu`; needs the `wgpu` feature).
    Wgpu,
}

impl BackendKind {
    /// Every backend this build can run.
    pub fn built() -> Vec<BackendKind> {
        let mut v = vec![BackendKind::Flex];
        if cfg!(feature = "ndarray") {
            v.push(BackendKind::NdArray);
        }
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
            BackendKind::NdArray => ndarray_device(),
            BackendKind::Wgpu => wgpu_device(),
        }
    }
}

#[cfg(feature = "ndarray")]
fn ndarray_device() -> Result<Device, ModelError> {
    #[allow(deprecated)]
    Ok(Device::ndarray())
}

#[cfg(not(feature = "ndarray"))]
fn ndarray_device() -> Result<Device, ModelError> {
    Err(ModelError::Device {
        name: "ndarray".into(),
        message: "this build has no ndarray backend; rebuild with `--features drape-model/ndarray`".into(),
    })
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

/// Whether `x` is on the flex device without autodiff, in f32: the inference path where the model's own
/// CPU kernels (`dense_conv`, `gelu`) replace burn's ops (unless [`burn_ops_forced`]).
pub(crate) fn flex_inference<const D: usize>(x: &burn::tensor::Tensor<D>) -> bool {
    let device = x.device();
    device == Device::flex() && !device.is_autodiff() && x.dtype() == burn::tensor::DType::F32 && !burn_ops_forced()
}

/// Whether `x` is on the flex autodiff device in f32: training, where the GELU is the model's own
/// (`activation::gelu`; unless [`burn_ops_forced`]).
pub(crate) fn flex_training<const D: usize>(x: &burn::tensor::Tensor<D>) -> bool {
    x.device() == Device::flex().autodiff() && x.dtype() == burn::tensor::DType::F32 && !burn_ops_forced()
}

/// Which of the model's own CPU kernels run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelPath {
    /// None: every op as burn has it (`DRAPE_KERNELS=burn`).
    Burn,
    /// The portable forms only (`DRAPE_KERNELS=portable`): the scalar GELU and tanh, burn's ops where a
    /// kernel has no portable form (the direct convolution, the fused block). What a CPU without
    /// AVX2 runs.
    Portable,
    /// AVX2 + FMA (`DRAPE_KERNELS=avx2`; the default where the CPU has them and not AVX-512): the
    /// direct convolution (a 6 × 16 microkernel), the fused ConvNeXt block on it, the GELU, the
    /// training GELU and tanh 8 lanes at a time.
    Avx2,
    /// The AVX-512 kernels (the default where the CPU has avx512f).
    Avx512,
}

impl KernelPath {
    pub fn name(self) -> &'static str {
        match self {
            KernelPath::Burn => "burn",
            KernelPath::Portable => "portable",
            KernelPath::Avx2 => "avx2",
            KernelPath::Avx512 => "avx512",
        }
    }
}

/// The kernels this process runs: the best the CPU has, or what `DRAPE_KERNELS` (burn, portable,
/// avx2, auto) asks for, never more than the CPU has (to measure what the kernels buy, and to run a CPU's
/// fallback on a machine that has more). Read once per process; an unknown value is named on stderr.
pub fn kernel_path() -> KernelPath {
    static PATH: std::sync::OnceLock<KernelPath> = std::sync::OnceLock::new();
    *PATH.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        let (avx512, avx2) = (
            std::is_x86_feature_detected!("avx512f"),
            std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma"),
        );
        #[cfg(not(target_arch = "x86_64"))]
        let (avx512, avx2) = (false, false);
        let best = if avx512 {
            KernelPath::Avx512
        } else if avx2 {
            KernelPath::Avx2
        } else {
            KernelPath::Portable
        };
        match std::env::var("DRAPE_KERNELS").as_deref() {
            Ok("burn") => KernelPath::Burn,
            Ok("portable") => KernelPath::Portable,
            Ok("avx2") if avx2 => KernelPath::Avx2,
            Ok("auto") | Ok("") | Err(_) => best,
            Ok(other) => {
                eprintln!(
                    "DRAPE_KERNELS={other}: unknown or not on this CPU (burn, portable, avx2, auto); running {}",
                    best.name()
                );
                best
            }
        }
    })
}

/// [`kernel_path`] is [`KernelPath::Burn`].
pub fn burn_ops_forced() -> bool {
    kernel_path() == KernelPath::Burn
}

/// The AVX-512 kernels may run: the CPU has them and [`kernel_path`] allows them.
pub(crate) fn avx512_allowed() -> bool {
    kernel_path() == KernelPath::Avx512
}

/// The AVX2 + FMA kernels run (the CPU has them, and [`kernel_path`] chose them over AVX-512's).
pub(crate) fn avx2_allowed() -> bool {
    kernel_path() == KernelPath::Avx2
}

/// Keep large freed buffers in the process for reuse (glibc only; elsewhere a no-op). Call it first
/// thing in `main`, before threads start; it is process-wide, so a library never calls it itself.
///
/// Why: the CPU backend allocates a fresh output buffer for every op, and glibc serves each buffer
/// over its mmap threshold (≤ 32 MiB) with a fresh mapping that it unmaps on free, so every op
/// page-faults its whole output in again: at 512×256 one 128-channel activation is 64 MiB. On this
/// project's VMs that first touch runs at ~0.4 GB/s. Served from the heap instead, and with the heap
/// not trimmed below 1 GiB of free space, the buffers are reused: a ConvNeXt block at 32 channels and
/// 512×256 went from 654 to 524 ms, its first pointwise layer from 257 to 62 ms (notes/model-perf.md).
/// The resident set then stays at its peak rather than falling between frames.
pub fn keep_large_buffers() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // mallopt parameters from <malloc.h>.
        unsafe extern "C" {
            fn mallopt(param: i32, value: i32) -> i32;
        }
        const M_TRIM_THRESHOLD: i32 = -1;
        const M_MMAP_MAX: i32 = -4;
        // SAFETY: mallopt only sets allocator parameters; it is called before other threads exist.
        unsafe {
            mallopt(M_MMAP_MAX, 0);
            mallopt(M_TRIM_THRESHOLD, 1 << 30);
        }
    }
}
