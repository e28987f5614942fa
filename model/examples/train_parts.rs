//! Where a training step's time goes on the flex autodiff device: the small config's upscalers and
//! ConvNeXt blocks and LayerNorm2d at their shapes, forward and backward timed apart (best of 3), with the model's
//! own backward node for the convolutions (`kernels::conv_grad`); `DRAPE_KERNELS=burn` times burn's
//! ops throughout instead (notes/model-perf.md, session 22).
//! `RAYON_NUM_THREADS=1 cargo run --release -p drape-model --example train_parts -- [B C H W]...`
use std::time::Instant;

use burn::prelude::*;
use burn::tensor::Distribution;
use drape_model::block::{ConvNextBlockConfig, LayerNorm2dConfig};
use drape_model::config::UpscalerConfig;

/// Forward (through a scalar loss) and backward ms of `f`, best of 3 after a warm-up.
fn fwd_bwd(f: &dyn Fn() -> Tensor<4>, weight: &Tensor<4>) -> (f64, f64) {
    let run = || {
        let t = Instant::now();
        let loss = (f() * weight.clone()).sum();
        let _ = loss.clone().into_data();
        let t1 = Instant::now();
        drop(loss.backward());
        (
            t1.duration_since(t).as_secs_f64() * 1e3,
            t1.elapsed().as_secs_f64() * 1e3,
        )
    };
    run();
    (0..3)
        .map(|_| run())
        .fold((f64::MAX, f64::MAX), |b, (x, y)| (b.0.min(x), b.1.min(y)))
}

fn main() {
    let a: Vec<usize> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    let shapes: Vec<[usize; 4]> = if a.is_empty() {
        vec![[4, 8, 256, 128], [4, 16, 64, 32], [4, 32, 16, 8], [4, 64, 8, 4]]
    } else {
        a.chunks(4).map(|c| [c[0], c[1], c[2], c[3]]).collect()
    };
    drape_model::backend::keep_large_buffers();
    let dev = Device::flex().autodiff();
    println!("kernels: {}", drape_model::backend::kernel_path().name());
    // The small config's upscalers: level 0 at 64×32 (kernel 3), level 1 at 128×64 (kernel 5);
    // 3 → 32 → 16 → 16 → 8 → 3 channels; batch 4.
    for (k, h, w) in [(3, 64, 32), (5, 128, 64)] {
        let up = UpscalerConfig {
            kernel: k,
            channels: vec![32, 16, 16, 8],
        }
        .init(&dev);
        let x = Tensor::<4>::random([4, 3, h, w], Distribution::Normal(0.0, 1.0), &dev).require_grad();
        let m = Tensor::<4>::ones([4, 1, h, w], &dev).mul_scalar(0.5);
        let r = Tensor::<4>::random([4, 3, h, w], Distribution::Normal(0.0, 1.0), &dev);
        let (f, b) = fwd_bwd(&|| up.fill(x.clone(), m.clone()), &r);
        println!("upscaler k{k} at 4 x {h} x {w}: forward {f:7.1} ms, backward {b:7.1} ms");
    }
    for [b, c, h, w] in shapes {
        let block = ConvNextBlockConfig::new(c, 7).init(&dev);
        let x = Tensor::<4>::random([b, c, h, w], Distribution::Normal(0.0, 1.0), &dev).require_grad();
        let r = Tensor::<4>::random([b, c, h, w], Distribution::Normal(0.0, 1.0), &dev);
        let (f, bk) = fwd_bwd(&|| block.forward_ops(x.clone()), &r);
        println!("block {b} x {c:>3} x {h:>3} x {w:>3}: forward {f:7.1} ms, backward {bk:7.1} ms");
        let norm = LayerNorm2dConfig::new(c).init(&dev);
        let (f, bk) = fwd_bwd(&|| norm.forward(x.clone()), &r);
        println!("norm  {b} x {c:>3} x {h:>3} x {w:>3}: forward {f:7.1} ms, backward {bk:7.1} ms");
    }
}
