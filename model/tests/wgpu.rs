//! burn-wgpu against the CPU backend on small tensors (outputs equal within 1e-4 relative).
//! Needs the `wgpu` feature and a Vulkan/Metal/DX12 adapter (lavapipe works, slowly); run with
//! autotuning at its minimum so that the first kernels do not take minutes:
//!
//!     CUBECL_AUTOTUNE_LEVEL=minimal cargo test -p drape-model --release --features wgpu --test wgpu
#![cfg(feature = "wgpu")]

use std::path::PathBuf;

use drape_model::block::ConvNextBlockConfig;
use drape_model::burn::prelude::*;
use drape_model::checkpoint::{load_pyramid, save_pyramid};
use drape_model::noise::gaussian;
use drape_model::torch_import::import_pyramid;
use drape_model::{BackendKind, Conditions, PyramidConfig, SampleOptions};

fn values(t: Tensor<4>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

fn assert_close(name: &str, got: &[f32], want: &[f32]) {
    let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-6);
    let worst = got.iter().zip(want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(
        worst / scale <= 1e-4,
        "{name}: max |wgpu - flex| = {worst} (scale {scale})"
    );
}

#[test]
fn one_block_matches_flex() {
    let cpu = BackendKind::Flex.device().unwrap();
    let gpu = BackendKind::Wgpu.device().unwrap();
    let block = ConvNextBlockConfig::new(8, 7).with_layer_scale(0.5).init(&cpu);
    let x = gaussian([1, 8, 16, 8], 3, 0, &cpu);
    let want = values(block.forward(x.clone()));
    let block_gpu = block.to_device(&gpu);
    let got = values(block_gpu.forward(x.to_device(&gpu)));
    assert_close("block", &got, &want);
}

#[test]
fn tiny_pyramid_sample_matches_flex() {
    let cpu = BackendKind::Flex.device().unwrap();
    let gpu = BackendKind::Wgpu.device().unwrap();
    let config = PyramidConfig::from_json(include_str!("fixtures/tiny.json"), "tiny.json").unwrap();
    let fixture = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny_pyramid.pt");
    let (model, _) = import_pyramid(&fixture, &config, &cpu).unwrap();
    let dir = tempfile::tempdir().unwrap();
    save_pyramid(&model, &config, dir.path()).unwrap();
    let model_gpu = load_pyramid(dir.path(), &config, &gpu).unwrap();
    let [h, w] = config.atlas;
    let conds = |d: &Device| {
        let mask = gaussian([1, 1, h, w], 1, 0, d).greater_elem(-0.5).float();
        let t = gaussian([1, 3, h, w], 2, 0, d) * mask.clone();
        let b = gaussian([1, 3, h, w], 3, 0, d) * mask.clone();
        Conditions::new(&config, t, b, mask)
    };
    let want = model.sample(&conds(&cpu), SampleOptions::seed(9)).unwrap();
    let got = model_gpu.sample(&conds(&gpu), SampleOptions::seed(9)).unwrap();
    for (i, (g, w)) in got.levels.iter().zip(&want.levels).enumerate() {
        assert_close(&format!("level {i}"), &values(g.clone()), &values(w.clone()));
    }
    assert_close("uv", &values(got.uv), &values(want.uv));
}
