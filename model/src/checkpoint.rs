//! Checkpoints: every part is saved as burnpack weights (`<part>.bpk`) with its config as JSON beside
//! them (`<part>.json`); loading checks the stored config against the expected one and names the
//! first field that differs. A whole pyramid is a directory: `config.json` plus one pair per part
//! (`conditions.template`, `conditions.body`, `conditions.normals`, `levels.<i>`, `vae_norm`, and
//! `motion` for a model that reads motion cues).

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::prelude::Device;
use burn::store::{BurnpackStore, ModuleSnapshot};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

use crate::config::PyramidConfig;
use crate::error::ModelError;
use crate::pyramid::Pyramid;

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ModelError + '_ {
    move |source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn ckpt_err(path: &Path, message: impl Into<String>) -> ModelError {
    ModelError::Checkpoint {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// `base` with `.ext` appended (part names contain dots: `levels.0`, `conditions.body`).
fn with_suffix(base: &Path, ext: &str) -> PathBuf {
    let mut s = base.as_os_str().to_os_string();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

fn weights_path(base: &Path) -> PathBuf {
    with_suffix(base, "bpk")
}

fn config_path(base: &Path) -> PathBuf {
    with_suffix(base, "json")
}

fn write_err(e: drape_formats::atomic::WriteError) -> ModelError {
    ModelError::Io {
        path: e.path,
        source: e.source,
    }
}

/// Saves `module` to `<base>.bpk` and `config` to `<base>.json`.
pub fn save_part<M: Module, C: Serialize>(module: &M, config: &C, base: &Path) -> Result<(), ModelError> {
    // Both files atomically (drape_formats::atomic): burn writes the weights under the temporary name.
    let weights = weights_path(base);
    let file = drape_formats::atomic::AtomicFile::reserve(&weights);
    let mut store = BurnpackStore::from_file(file.tmp_path())
        .overwrite(true)
        .auto_extension(false);
    module
        .save_into(&mut store)
        .map_err(|e| ckpt_err(&weights, format!("saving weights: {e}")))?;
    drop(store);
    file.commit().map_err(write_err)?;
    let json = serde_json::to_string_pretty(config).expect("configs serialise");
    drape_formats::atomic::write_bytes(&config_path(base), json.as_bytes()).map_err(write_err)
}

/// Reads the config stored beside `<base>.bpk`.
pub fn read_part_config<C: DeserializeOwned>(base: &Path) -> Result<C, ModelError> {
    let path = config_path(base);
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    serde_json::from_str(&text).map_err(|e| ckpt_err(&path, format!("config: {e}")))
}

/// Loads `<base>.bpk` into the module `init` builds from `expected`, after checking that the stored
/// config equals `expected`.
pub fn load_part<M: Module, C: Serialize + DeserializeOwned>(
    base: &Path,
    expected: &C,
    init: impl FnOnce(&C) -> M,
) -> Result<M, ModelError> {
    let path = config_path(base);
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    let found = typed::<C>(&text).map_err(|e| ckpt_err(&path, format!("config: {e}")))?;
    let want = serde_json::to_value(expected).expect("configs serialise");
    if let Some((field, f, e)) = first_difference(&found, &want, String::new()) {
        return Err(ModelError::ConfigMismatch {
            path,
            field,
            found: f,
            expected: e,
        });
    }
    let weights = weights_path(base);
    if !weights.exists() {
        return Err(ckpt_err(&weights, "weights file is missing"));
    }
    let mut module = init(expected);
    let mut store = BurnpackStore::from_file(&weights).auto_extension(false);
    let result = module
        .load_from(&mut store)
        .map_err(|e| ckpt_err(&weights, format!("loading weights: {e}")))?;
    if !result.errors.is_empty() {
        return Err(ckpt_err(
            &weights,
            format!("{} tensors failed to load: {:?}", result.errors.len(), result.errors),
        ));
    }
    if let Some((name, _)) = result.missing.first() {
        return Err(ckpt_err(
            &weights,
            format!("tensor `{name}` is missing ({} missing)", result.missing.len()),
        ));
    }
    Ok(module)
}

/// A stored config as its type reads it, back to JSON: fields saved before they existed take their
/// serde defaults (a model saved before its motion config recorded the cues' version is version 1),
/// so only what the type means is compared, not how old the file is.
/// A key the type does not know (a config from a newer build) stays an error, named by its path.
fn typed<C: Serialize + DeserializeOwned>(text: &str) -> Result<Value, String> {
    let raw: Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
    let read = serde_json::from_value::<C>(raw.clone()).map_err(|e| e.to_string())?;
    let read = serde_json::to_value(read).map_err(|e| e.to_string())?;
    match first_unknown(&raw, &read, String::new()) {
        Some(path) => Err(format!(
            "`{path}` is not a field this build knows (a checkpoint of a newer drape?)"
        )),
        None => Ok(read),
    }
}

/// The first key of `raw` (at any depth) that `read` does not have.
fn first_unknown(raw: &Value, read: &Value, at: String) -> Option<String> {
    match (raw, read) {
        (Value::Object(a), Value::Object(b)) => a.iter().find_map(|(k, x)| {
            let p = if at.is_empty() { k.clone() } else { format!("{at}.{k}") };
            match b.get(k) {
                Some(y) => first_unknown(x, y, p),
                None => Some(p),
            }
        }),
        (Value::Array(a), Value::Array(b)) => a
            .iter()
            .zip(b)
            .enumerate()
            .find_map(|(i, (x, y))| first_unknown(x, y, format!("{at}[{i}]"))),
        _ => None,
    }
}

/// The first path where two JSON values differ, with both sides.
fn first_difference(found: &Value, want: &Value, at: String) -> Option<(String, String, String)> {
    match (found, want) {
        (Value::Object(a), Value::Object(b)) => {
            let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let p = if at.is_empty() { k.clone() } else { format!("{at}.{k}") };
                match (a.get(k), b.get(k)) {
                    (Some(x), Some(y)) => {
                        if let Some(d) = first_difference(x, y, p) {
                            return Some(d);
                        }
                    }
                    (x, y) => return Some((p, show(x), show(y))),
                }
            }
            None
        }
        (Value::Array(a), Value::Array(b)) => {
            if a.len() != b.len() {
                return Some((at, format!("{} entries", a.len()), format!("{} entries", b.len())));
            }
            a.iter()
                .zip(b)
                .enumerate()
                .find_map(|(i, (x, y))| first_difference(x, y, format!("{at}[{i}]")))
        }
        (a, b) if a == b => None,
        (a, b) => Some((
            if at.is_empty() { "(root)".into() } else { at },
            a.to_string(),
            b.to_string(),
        )),
    }
}

fn show(v: Option<&Value>) -> String {
    v.map(|v| v.to_string()).unwrap_or_else(|| "nothing".into())
}

/// Saves every part of `model` and the whole config into directory `dir`.
pub fn save_pyramid(model: &Pyramid, config: &PyramidConfig, dir: &Path) -> Result<(), ModelError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    drape_formats::atomic::write_bytes(&dir.join("config.json"), config.to_json().as_bytes()).map_err(write_err)?;
    let c = &config.conditions;
    save_part(
        &model.conditions.template,
        &c.template,
        &dir.join("conditions.template"),
    )?;
    save_part(&model.conditions.body, &c.body, &dir.join("conditions.body"))?;
    save_part(&model.conditions.normals, &c.normals, &dir.join("conditions.normals"))?;
    for (i, (level, lc)) in model.levels.iter().zip(&config.levels).enumerate() {
        save_part(level, lc, &dir.join(format!("levels.{i}")))?;
    }
    save_part(&model.vae_norm, &config.vae_norm, &dir.join("vae_norm"))?;
    match (&model.motion, &config.motion) {
        (Some(m), Some(mc)) => save_part(m, mc, &dir.join("motion")),
        _ => Ok(()),
    }
}

/// Loads a pyramid saved by [`save_pyramid`], checking every stored config against `expected`.
pub fn load_pyramid(dir: &Path, expected: &PyramidConfig, device: &Device) -> Result<Pyramid, ModelError> {
    let path = dir.join("config.json");
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    let found = typed::<PyramidConfig>(&text).map_err(|e| ckpt_err(&path, format!("config: {e}")))?;
    let want = serde_json::to_value(expected).expect("configs serialise");
    if let Some((field, f, e)) = first_difference(&found, &want, String::new()) {
        return Err(ModelError::ConfigMismatch {
            path,
            field,
            found: f,
            expected: e,
        });
    }
    let c = &expected.conditions;
    let cond = |name: &str, cc: &crate::config::ConditionConfig| {
        load_part(&dir.join(format!("conditions.{name}")), cc, |cc| {
            crate::encoder::ConditionEncoder::new(&cc.encoder, cc.double_tanh, device)
        })
    };
    let conditions = crate::conditions::ConditionEncoders {
        template: cond("template", &c.template)?,
        body: cond("body", &c.body)?,
        normals: cond("normals", &c.normals)?,
    };
    let levels = expected
        .levels
        .iter()
        .enumerate()
        .map(|(i, lc)| load_part(&dir.join(format!("levels.{i}")), lc, |lc| lc.init(device)))
        .collect::<Result<Vec<_>, _>>()?;
    let vae_norm = load_part(&dir.join("vae_norm"), &expected.vae_norm, |v| v.init(device))?;
    let code = expected.code_shape();
    let motion = expected
        .motion
        .map(|mc| load_part(&dir.join("motion"), &mc, |mc| mc.init(code, device)))
        .transpose()?;
    Ok(Pyramid {
        conditions,
        levels,
        vae_norm,
        motion,
    })
}

/// Loads a pyramid with the config stored in its directory.
pub fn open_pyramid(dir: &Path, device: &Device) -> Result<(Pyramid, PyramidConfig), ModelError> {
    let path = dir.join("config.json");
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    let config = PyramidConfig::from_json(&text, &path.display().to_string())?;
    let model = load_pyramid(dir, &config, device)?;
    Ok((model, config))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::MotionConfig;

    /// A config saved before a field existed reads with the field's default (the shipped model's
    /// motion config has no `version`: it is version 1); a key the type does not know is refused,
    /// named by its path, at any depth.
    #[test]
    fn stored_configs_compare_as_their_type_reads_them() {
        let old = typed::<MotionConfig>(r#"{"cues": 33, "hidden": 64}"#).unwrap();
        assert_eq!(old, serde_json::json!({"cues": 33, "hidden": 64, "version": 1}));
        let want = serde_json::to_value(MotionConfig {
            cues: 33,
            hidden: 64,
            version: 1,
        })
        .unwrap();
        assert_eq!(first_difference(&old, &want, String::new()), None);
        let e = typed::<MotionConfig>(r#"{"cues": 33, "hidden": 64, "lags": 5}"#).unwrap_err();
        assert!(e.contains("`lags`"), "{e}");
        let nested = r#"{"a": {"cues": 1, "hidden": 2, "extra": {"b": 1}}}"#;
        let e = typed::<std::collections::BTreeMap<String, MotionConfig>>(nested).unwrap_err();
        assert!(e.contains("`a.extra`"), "{e}");
    }
}
