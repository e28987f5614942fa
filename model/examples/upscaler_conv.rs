//! Measures the upscalers' dense convolutions (notes/model-perf.md): burn-flex's conv2d against
//! `dense_conv`'s direct AVX-512 kernel, per layer of the paper's 256-level upscaler (k5 at 256×128:
//! 3→256→128→64→32→3), best of 3, and PyTorch's figures for the same layers come from
//! `model/benches/torch_conv.py`.
//! `RAYON_NUM_THREADS=2 cargo run --release -p drape-model --example upscaler_conv -- [H W]`
use std::time::Instant;

use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2dConfig;
use burn::prelude::*;
use burn::tensor::Distribution;
use drape_model::upscaler::{conv_forward, direct_conv_available};

fn best_of(n: usize, mut f: impl FnMut() -> Vec<f32>) -> (f64, Vec<f32>) {
    let mut out = f();
    let mut best = f64::MAX;
    for _ in 0..n {
        let t = Instant::now();
        out = f();
        best = best.min(t.elapsed().as_secs_f64());
    }
    (best, out)
}

fn main() {
    let a: Vec<usize> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    let (h, w) = (a.first().copied().unwrap_or(256), a.get(1).copied().unwrap_or(128));
    assert!(
        direct_conv_available(),
        "this CPU has no avx512f: burn's conv2d is all there is"
    );
    let dev = Device::flex();
    let k = 5;
    let mut total = [0.0f64; 2];
    println!("layer at {h}x{w}  GFLOP   burn ms (GFLOP/s)   dense_conv ms (GFLOP/s)");
    for (cin, cout) in [(3, 256), (256, 128), (128, 64), (64, 32), (32, 3)] {
        let conv = Conv2dConfig::new([cin, cout], [k, k])
            .with_padding(PaddingConfig2d::Same)
            .init(&dev);
        let x = Tensor::<4>::random([1, cin, h, w], Distribution::Normal(0.0, 1.0), &dev);
        let values = |t: Tensor<4>| t.into_data().try_into_vec::<f32>().unwrap();
        let (t_burn, want) = best_of(3, || values(conv.forward(x.clone())));
        let (t_dense, got) = best_of(3, || values(conv_forward(&conv, x.clone())));
        let diff = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(diff < 1e-3, "{cin}->{cout}: max diff {diff} against burn");
        let gflop = 2.0 * (cin * cout * k * k * h * w) as f64 / 1e9;
        println!(
            "{cin:>3}->{cout:<3} k{k}      {gflop:6.2}  {:8.1} ({:5.1})     {:8.1} ({:5.1})",
            t_burn * 1e3,
            gflop / t_burn,
            t_dense * 1e3,
            gflop / t_dense
        );
        total[0] += t_burn;
        total[1] += t_dense;
    }
    println!(
        "whole upscaler: burn {:.1} ms, dense_conv {:.1} ms",
        total[0] * 1e3,
        total[1] * 1e3
    );
}
