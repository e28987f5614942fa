//! Import of the authors' PyTorch checkpoint layout, on fixtures written by PyTorch CPU
//! (`tests/fixtures/make_torch_fixture.py`): the imported networks must give PyTorch's outputs.

use std::path::PathBuf;

use drape_model::burn::prelude::*;
use drape_model::burn::store::pytorch_reader::PytorchReader;
use drape_model::torch_import::{TorchStateDict, import_pyramid, import_vae_norm};
use drape_model::{Conditions, Latents, LevelImages, ModelError, PyramidConfig};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn tiny() -> PyramidConfig {
    PyramidConfig::from_json(include_str!("fixtures/tiny.json"), "tiny.json").unwrap()
}

struct Io(PytorchReader, Device);

impl Io {
    fn get(&self, key: &str) -> Tensor<4> {
        let t = self.0.get(key).unwrap_or_else(|| panic!("io has no {key}"));
        let shape: [usize; 4] = t.shape().try_into().unwrap();
        let v: Vec<f32> = t
            .read()
            .unwrap()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        Tensor::from_data(TensorData::new(v, shape), &self.1)
    }
}

fn assert_close(name: &str, got: Tensor<4>, want: Tensor<4>) {
    assert_eq!(got.dims(), want.dims(), "{name}");
    let g = got.into_data().try_to_vec::<f32>().unwrap();
    let w = want.into_data().try_to_vec::<f32>().unwrap();
    let scale = w.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(scale > 1e-3, "{name}: reference is all zero");
    let worst = g.iter().zip(&w).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(
        worst <= 1e-4 * scale.max(1.0),
        "{name}: max |burn - torch| = {worst} (scale {scale})"
    );
}

#[test]
fn imported_pyramid_gives_pytorchs_outputs() {
    let device = Device::flex();
    let config = tiny();
    let (model, report) = import_pyramid(&fixture("tiny_pyramid.pt"), &config, &device).unwrap();
    assert!(report.unused.is_empty(), "{:?}", report.unused);
    assert!(report.loaded > 50, "{}", report.loaded);
    // The duplicate stem keys are present in the file and were read (and found equal).
    let sd = TorchStateDict::open(&fixture("tiny_pyramid.pt"), &device).unwrap();
    assert!(
        sd.keys()
            .iter()
            .any(|k| k == "levels.0.encoder.encoder.model.stem.0.weight")
    );
    assert!(
        sd.keys()
            .iter()
            .any(|k| k == "levels.0.encoder.encoder.model.layers.0.0.weight")
    );
    assert!(
        sd.keys()
            .iter()
            .any(|k| k == "levels.1.decoder.decoder.model.layers.1.0.weight")
    );

    let io = Io(PytorchReader::new(fixture("tiny_io.pt")).unwrap(), device.clone());
    let conds =
        Conditions::new(&config, io.get("template"), io.get("body"), io.get("mask")).with_normals(io.get("normals"));
    let latents = Latents {
        levels: vec![io.get("eps_0"), io.get("eps_1")],
        vae_norm: io.get("eps_norm"),
    };
    let out = model.sample_with_latents(&conds, &latents, None).unwrap();
    assert_close("sample level 0", out.levels[0].clone(), io.get("sample_level_0"));
    assert_close("sample uv", out.uv, io.get("sample_uv"));

    let target = io.get("target");
    let normals = io.get("normals");
    let images: Vec<LevelImages> = conds
        .level_masks
        .iter()
        .map(|m| LevelImages::downscaled(&target, &conds.template, &conds.body, &normals, m))
        .collect();
    let r = model.reconstruct(&conds, &images, None).unwrap();
    assert_close("reconstruction uv", r.uv, io.get("recon_uv"));

    let (vae_norm, _) = import_vae_norm(&fixture("tiny_vae_norm.pt"), &config.vae_norm, &device).unwrap();
    let z_tb = model
        .conditions
        .encode_template_body(conds.template.clone(), conds.body.clone());
    let generated = vae_norm.decode(io.get("eps_norm"), z_tb, conds.mask.clone());
    assert_close("VAE_norm normals", generated, io.get("vae_norm_out"));
    let post = vae_norm.encode(normals, conds.template.clone(), conds.body.clone());
    assert_close("VAE_norm mean", post.mean, io.get("vae_norm_mean"));
    assert_close("VAE_norm log-variance", post.log_var, io.get("vae_norm_log_var"));
}

#[test]
fn a_config_that_does_not_match_the_file_is_an_error_naming_the_key() {
    let device = Device::flex();
    let mut config = tiny();
    config.levels[1].decoder.kernel = 3;
    let err = import_pyramid(&fixture("tiny_pyramid.pt"), &config, &device)
        .map(|_| ())
        .unwrap_err();
    match err {
        ModelError::TorchTensor { key, message, .. } => {
            assert!(
                key.starts_with("levels.1.decoder.decoder.model.layers.0.0.block.0.weight"),
                "{key}"
            );
            assert!(message.contains("shape"), "{message}");
        }
        e => panic!("unexpected {e}"),
    }
    // Fewer blocks than the file: the leftover keys are reported.
    let mut config = tiny();
    config.levels[0].decoder.stages[0].2 = 1;
    let err = import_pyramid(&fixture("tiny_pyramid.pt"), &config, &device)
        .map(|_| ())
        .unwrap_err();
    assert!(err.to_string().contains("not used by the config"), "{err}");
}
