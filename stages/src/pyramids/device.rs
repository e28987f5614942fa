//! The device a run names (`--device cpu|gpu`) and the backend it means.

use drape_model::BackendKind;

/// A device name that is neither `cpu` nor `gpu`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("device `{0}`: expected cpu or gpu")]
pub struct UnknownDevice(pub String);

/// `cpu` or `gpu` → the backend.
pub fn backend_named(device: &str) -> Result<BackendKind, UnknownDevice> {
    match device {
        "cpu" => Ok(BackendKind::Flex),
        "gpu" => Ok(BackendKind::Wgpu),
        other => Err(UnknownDevice(other.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_map_to_backends_and_others_are_refused() {
        assert_eq!(backend_named("cpu"), Ok(BackendKind::Flex));
        assert_eq!(backend_named("gpu"), Ok(BackendKind::Wgpu));
        let e = backend_named("tpu").unwrap_err();
        assert_eq!(e.to_string(), "device `tpu`: expected cpu or gpu");
    }
}
