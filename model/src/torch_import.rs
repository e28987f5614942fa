//! Import of the authors' published PyTorch checkpoints: a dict whose key `model` holds the state
//! dict, with their module layout (`levels.i.encoder.encoder.model.layers.N.M.block.K.weight`,
//! `levels.i.encoder.mean_branch...`, `levels.i.decoder.decoder.model...`,
//! `levels.i.upscale_enhancer.seq.K...`, `static_enc...`, `body_enc...`, `norm_enc...`). Their ConvNeXt
//! stem is registered twice (as `stem` and as `layers.0`, the decoder's as `stem` and `layers.1`):
//! both copies must agree.
//!
//! Layout conversions: Linear weights are `[out, in]` in PyTorch and `[in, out]` in burn (transposed);
//! conv and transposed-conv weights share the layout; LayerNorm/BatchNorm `weight`/`bias` are burn's
//! `gamma`/`beta`; BatchNorm running statistics are loaded; `num_batches_tracked` is ignored.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use burn::module::{Param, RunningState};
use burn::nn::conv::{Conv2d, ConvTranspose2d};
use burn::nn::{BatchNorm, LayerNorm, Linear};
use burn::prelude::*;
use burn::store::pytorch_reader::{DType as TorchDType, PytorchReader, Tensor as TorchTensor};

use crate::block::{BlockStack, ConvNextBlock, LayerNorm2d};
use crate::config::{PyramidConfig, VaeNormConfig};
use crate::decoder::Decoder;
use crate::encoder::{ConditionEncoder, ConvNextEncoder, VariationalEncoder};
use crate::error::ModelError;
use crate::pyramid::Pyramid;
use crate::upscaler::Upscaler;
use crate::vae_norm::VaeNorm;

/// The tensors of a PyTorch state dict, with bookkeeping of which keys the import used.
pub struct TorchStateDict {
    path: PathBuf,
    tensors: HashMap<String, TorchTensor>,
    used: BTreeSet<String>,
    device: Device,
}

/// What an import used and left.
#[derive(Clone, Debug, Default)]
pub struct ImportReport {
    pub loaded: usize,
    /// Keys present in the file that no parameter took (other than `num_batches_tracked`).
    pub unused: Vec<String>,
}

impl TorchStateDict {
    /// Opens a `.pt`/`.pth` file; the state dict under `model` when there is one, else the top level.
    pub fn open(path: &Path, device: &Device) -> Result<Self, ModelError> {
        let torch_err = |e: burn::store::pytorch_reader::PytorchError| ModelError::Torch {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let reader = match PytorchReader::with_top_level_key(path, "model") {
            Ok(r) if !r.is_empty() => r,
            _ => PytorchReader::new(path).map_err(torch_err)?,
        };
        Ok(Self {
            path: path.to_path_buf(),
            tensors: reader.into_tensors(),
            used: BTreeSet::new(),
            device: device.clone(),
        })
    }

    pub fn keys(&self) -> Vec<String> {
        let mut k: Vec<String> = self.tensors.keys().cloned().collect();
        k.sort();
        k
    }

    fn err(&self, key: &str, message: String) -> ModelError {
        ModelError::TorchTensor {
            path: self.path.clone(),
            key: key.into(),
            message,
        }
    }

    /// The values of `key` as f32, checked against `shape`.
    fn values(&mut self, key: &str, shape: &[usize]) -> Result<Vec<f32>, ModelError> {
        let t = self.tensors.get(key).ok_or_else(|| self.err(key, "missing".into()))?;
        if t.shape() != shape {
            return Err(self.err(key, format!("shape {:?}, expected {:?}", t.shape(), shape)));
        }
        let bytes = t.read().map_err(|e| self.err(key, e.to_string()))?;
        let v: Vec<f32> = match t.dtype() {
            TorchDType::F32 => bytes
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect(),
            TorchDType::F64 => bytes
                .chunks_exact(8)
                .map(|b| f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]) as f32)
                .collect(),
            other => return Err(self.err(key, format!("dtype {other:?}, expected float32 or float64"))),
        };
        self.used.insert(key.to_string());
        Ok(v)
    }

    fn tensor<const D: usize>(&mut self, key: &str, shape: [usize; D]) -> Result<Tensor<D>, ModelError> {
        let v = self.values(key, &shape)?;
        Ok(Tensor::from_data(TensorData::new(v, shape), &self.device))
    }

    /// A parameter registered under two names (the ConvNeXt stem): loads `primary`, and when
    /// `alias` is present too, checks that both hold the same values.
    fn tensor_aliased<const D: usize>(
        &mut self,
        primary: &str,
        alias: &str,
        shape: [usize; D],
    ) -> Result<Tensor<D>, ModelError> {
        let (main, other) = if self.tensors.contains_key(primary) {
            (primary, alias)
        } else {
            (alias, primary)
        };
        let v = self.values(main, &shape)?;
        if self.tensors.contains_key(other) {
            let w = self.values(other, &shape)?;
            if v != w {
                return Err(self.err(other, format!("duplicate of `{main}` holds different values")));
            }
        }
        Ok(Tensor::from_data(TensorData::new(v, shape), &self.device))
    }

    pub fn report(&self) -> ImportReport {
        let unused = self
            .keys()
            .into_iter()
            .filter(|k| !self.used.contains(k) && !k.ends_with("num_batches_tracked"))
            .collect();
        ImportReport {
            loaded: self.used.len(),
            unused,
        }
    }
}

fn set<const D: usize>(p: &mut Param<Tensor<D>>, t: Tensor<D>) {
    let old = std::mem::replace(p, Param::from_tensor(t.clone()));
    *p = old.map(|_| t);
}

fn dims<const D: usize>(p: &Param<Tensor<D>>) -> [usize; D] {
    p.lazy_shape().dims()
}

/// `weight`/`bias` of a conv under `prefix` (`prefix2` the duplicate registration, if any).
fn load_conv(sd: &mut TorchStateDict, conv: &mut Conv2d, prefix: &str, alias: Option<&str>) -> Result<(), ModelError> {
    let ws = dims(&conv.weight);
    let w = match alias {
        Some(a) => sd.tensor_aliased(&format!("{prefix}.weight"), &format!("{a}.weight"), ws)?,
        None => sd.tensor(&format!("{prefix}.weight"), ws)?,
    };
    set(&mut conv.weight, w);
    if let Some(bias) = conv.bias.as_mut() {
        let bs = dims(bias);
        let b = match alias {
            Some(a) => sd.tensor_aliased(&format!("{prefix}.bias"), &format!("{a}.bias"), bs)?,
            None => sd.tensor(&format!("{prefix}.bias"), bs)?,
        };
        set(bias, b);
    }
    Ok(())
}

fn load_conv_t(
    sd: &mut TorchStateDict,
    conv: &mut ConvTranspose2d,
    prefix: &str,
    alias: Option<&str>,
) -> Result<(), ModelError> {
    let ws = dims(&conv.weight);
    let w = match alias {
        Some(a) => sd.tensor_aliased(&format!("{prefix}.weight"), &format!("{a}.weight"), ws)?,
        None => sd.tensor(&format!("{prefix}.weight"), ws)?,
    };
    set(&mut conv.weight, w);
    if let Some(bias) = conv.bias.as_mut() {
        let bs = dims(bias);
        let b = match alias {
            Some(a) => sd.tensor_aliased(&format!("{prefix}.bias"), &format!("{a}.bias"), bs)?,
            None => sd.tensor(&format!("{prefix}.bias"), bs)?,
        };
        set(bias, b);
    }
    Ok(())
}

fn load_ln(sd: &mut TorchStateDict, ln: &mut LayerNorm, prefix: &str, alias: Option<&str>) -> Result<(), ModelError> {
    let s = dims(&ln.gamma);
    let g = match alias {
        Some(a) => sd.tensor_aliased(&format!("{prefix}.weight"), &format!("{a}.weight"), s)?,
        None => sd.tensor(&format!("{prefix}.weight"), s)?,
    };
    set(&mut ln.gamma, g);
    if let Some(beta) = ln.beta.as_mut() {
        let b = match alias {
            Some(a) => sd.tensor_aliased(&format!("{prefix}.bias"), &format!("{a}.bias"), s)?,
            None => sd.tensor(&format!("{prefix}.bias"), s)?,
        };
        set(beta, b);
    }
    Ok(())
}

fn load_ln2d(
    sd: &mut TorchStateDict,
    ln: &mut LayerNorm2d,
    prefix: &str,
    alias: Option<&str>,
) -> Result<(), ModelError> {
    load_ln(sd, &mut ln.norm, prefix, alias)
}

/// PyTorch `[out, in]` → burn `[in, out]`.
fn load_linear(sd: &mut TorchStateDict, lin: &mut Linear, prefix: &str) -> Result<(), ModelError> {
    let [din, dout] = dims(&lin.weight);
    let w = sd.tensor(&format!("{prefix}.weight"), [dout, din])?;
    set(&mut lin.weight, w.transpose());
    if let Some(bias) = lin.bias.as_mut() {
        let b = sd.tensor(&format!("{prefix}.bias"), [dout])?;
        set(bias, b);
    }
    Ok(())
}

fn load_bn(sd: &mut TorchStateDict, bn: &mut BatchNorm, prefix: &str) -> Result<(), ModelError> {
    let s = dims(&bn.gamma);
    let g = sd.tensor(&format!("{prefix}.weight"), s)?;
    set(&mut bn.gamma, g);
    let b = sd.tensor(&format!("{prefix}.bias"), s)?;
    set(&mut bn.beta, b);
    let m = sd.tensor(&format!("{prefix}.running_mean"), s)?;
    bn.running_mean = RunningState::new(m);
    let v = sd.tensor(&format!("{prefix}.running_var"), s)?;
    bn.running_var = RunningState::new(v);
    Ok(())
}

/// torchvision's CNBlock: `block.0` depthwise conv, `block.2` LayerNorm, `block.3`/`block.5` Linear,
/// `layer_scale` `[C, 1, 1]`.
fn load_block(sd: &mut TorchStateDict, b: &mut ConvNextBlock, prefix: &str) -> Result<(), ModelError> {
    load_conv(sd, &mut b.dwconv, &format!("{prefix}.block.0"), None)?;
    load_ln(sd, &mut b.norm, &format!("{prefix}.block.2"), None)?;
    load_linear(sd, &mut b.pwconv1, &format!("{prefix}.block.3"))?;
    load_linear(sd, &mut b.pwconv2, &format!("{prefix}.block.5"))?;
    let s = dims(&b.layer_scale);
    let t = sd.tensor(&format!("{prefix}.layer_scale"), s)?;
    set(&mut b.layer_scale, t);
    Ok(())
}

fn load_stack(sd: &mut TorchStateDict, s: &mut BlockStack, prefix: &str) -> Result<(), ModelError> {
    for (m, b) in s.blocks.iter_mut().enumerate() {
        load_block(sd, b, &format!("{prefix}.{m}"))?;
    }
    Ok(())
}

/// `ConvNeXtBase` under `prefix` (`...model`): `layers.0` = `stem` (conv, LayerNorm), then per stage
/// `layers.{1+2s}` blocks and `layers.{2+2s}` (LayerNorm, conv) downsampling.
fn load_trunk(sd: &mut TorchStateDict, e: &mut ConvNextEncoder, prefix: &str) -> Result<(), ModelError> {
    load_conv(
        sd,
        &mut e.stem.conv,
        &format!("{prefix}.layers.0.0"),
        Some(&format!("{prefix}.stem.0")),
    )?;
    load_ln2d(
        sd,
        &mut e.stem.norm,
        &format!("{prefix}.layers.0.1"),
        Some(&format!("{prefix}.stem.1")),
    )?;
    for (s, stage) in e.stages.iter_mut().enumerate() {
        load_stack(sd, &mut stage.blocks, &format!("{prefix}.layers.{}", 1 + 2 * s))?;
        if let Some(down) = stage.downsample.as_mut() {
            load_ln2d(sd, &mut down.norm, &format!("{prefix}.layers.{}.0", 2 + 2 * s), None)?;
            load_conv(sd, &mut down.conv, &format!("{prefix}.layers.{}.1", 2 + 2 * s), None)?;
        }
    }
    Ok(())
}

/// `ConvNeXtReverseBase` under `prefix`: per stage `layers.{2s}` blocks; `layers.1` = `stem`
/// (transposed conv, LayerNorm); later `layers.{2s+1}` (LayerNorm, transposed conv); `last.1` Linear.
fn load_decoder(sd: &mut TorchStateDict, d: &mut Decoder, prefix: &str) -> Result<(), ModelError> {
    for (s, stage) in d.stages.iter_mut().enumerate() {
        load_stack(sd, &mut stage.blocks, &format!("{prefix}.layers.{}", 2 * s))?;
        let up = &mut stage.upsample;
        let p = format!("{prefix}.layers.{}", 2 * s + 1);
        if s == 0 {
            load_conv_t(sd, &mut up.conv, &format!("{p}.0"), Some(&format!("{prefix}.stem.0")))?;
            load_ln2d(sd, &mut up.norm, &format!("{p}.1"), Some(&format!("{prefix}.stem.1")))?;
        } else {
            load_ln2d(sd, &mut up.norm, &format!("{p}.0"), None)?;
            load_conv_t(sd, &mut up.conv, &format!("{p}.1"), None)?;
        }
    }
    load_linear(sd, &mut d.head, &format!("{prefix}.last.1"))
}

fn load_variational(sd: &mut TorchStateDict, v: &mut VariationalEncoder, prefix: &str) -> Result<(), ModelError> {
    load_trunk(sd, &mut v.trunk, &format!("{prefix}.encoder.model"))?;
    load_stack(sd, &mut v.mean_branch, &format!("{prefix}.mean_branch"))?;
    load_stack(sd, &mut v.var_branch, &format!("{prefix}.var_branch"))
}

fn load_condition(sd: &mut TorchStateDict, c: &mut ConditionEncoder, prefix: &str) -> Result<(), ModelError> {
    load_trunk(sd, &mut c.trunk, &format!("{prefix}.encoder.model"))
}

/// `seq`: conv at 0, 3, 6, ...; BatchNorm at 2, 5, 8, ...; the last conv after them.
fn load_upscaler(sd: &mut TorchStateDict, u: &mut Upscaler, prefix: &str) -> Result<(), ModelError> {
    let n = u.convs.len();
    for (i, (conv, bn)) in u.convs.iter_mut().zip(u.norms.iter_mut()).enumerate() {
        load_conv(sd, conv, &format!("{prefix}.seq.{}", 3 * i), None)?;
        load_bn(sd, bn, &format!("{prefix}.seq.{}", 3 * i + 2))?;
    }
    load_conv(sd, &mut u.out, &format!("{prefix}.seq.{}", 3 * n), None)
}

/// Builds the pyramid of `config` (VAE_norm freshly initialised; see [`import_vae_norm`]) and loads
/// the authors' pyramid checkpoint into it. Every parameter must be found with its shape; keys the
/// file has and the model does not are an error too (a config that does not match the file).
pub fn import_pyramid(
    path: &Path,
    config: &PyramidConfig,
    device: &Device,
) -> Result<(Pyramid, ImportReport), ModelError> {
    let mut sd = TorchStateDict::open(path, device)?;
    let mut model = config.init(device);
    load_condition(&mut sd, &mut model.conditions.template, "static_enc")?;
    load_condition(&mut sd, &mut model.conditions.body, "body_enc")?;
    load_condition(&mut sd, &mut model.conditions.normals, "norm_enc")?;
    for (i, level) in model.levels.iter_mut().enumerate() {
        load_variational(&mut sd, &mut level.encoder, &format!("levels.{i}.encoder"))?;
        load_decoder(
            &mut sd,
            &mut level.decoder,
            &format!("levels.{i}.decoder.decoder.model"),
        )?;
        if let Some(up) = level.upscaler.as_mut() {
            load_upscaler(&mut sd, up, &format!("levels.{i}.upscale_enhancer"))?;
        }
    }
    finish(sd, model)
}

/// Loads the authors' CVAENorm checkpoint (`encoder...`, `decoder.decoder.model...`; its own copies of
/// `static_enc`/`body_enc` are not used: the pyramid's shared condition encoders are).
pub fn import_vae_norm(
    path: &Path,
    config: &VaeNormConfig,
    device: &Device,
) -> Result<(VaeNorm, ImportReport), ModelError> {
    let mut sd = TorchStateDict::open(path, device)?;
    let mut model = config.init(device);
    load_variational(&mut sd, &mut model.encoder, "encoder")?;
    load_decoder(&mut sd, &mut model.decoder, "decoder.decoder.model")?;
    let mut report = sd.report();
    report
        .unused
        .retain(|k| !k.starts_with("static_enc.") && !k.starts_with("body_enc."));
    if let Some(k) = report.unused.first() {
        return Err(ModelError::TorchTensor {
            path: path.to_path_buf(),
            key: k.clone(),
            message: format!("not used by the VAE_norm config ({} such keys)", report.unused.len()),
        });
    }
    Ok((model, report))
}

fn finish<M>(sd: TorchStateDict, model: M) -> Result<(M, ImportReport), ModelError> {
    let report = sd.report();
    if let Some(k) = report.unused.first() {
        return Err(ModelError::TorchTensor {
            path: sd.path.clone(),
            key: k.clone(),
            message: format!(
                "not used by the config ({} such keys): the config does not match",
                report.unused.len()
            ),
        });
    }
    Ok((model, report))
}
