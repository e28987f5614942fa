//! Experiment (notes/model-perf.md, "Where the upscaler's time goes"): the upscaler's dense k5
//! convolution at 256×128 on burn-flex, whole vs in row strips (smaller im2col buffers), and with
//! `MATMUL=1` the plain GEMM of the same size, to tell the convolution's overhead from the GEMM's speed.
//! `RAYON_NUM_THREADS=2 cargo run --release -p drape-model --example conv_strips -- [CIN COUT STRIP...]`
use std::time::Instant;

use burn::prelude::*;
use burn::tensor::Distribution;
use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;

fn main() {
    let a: Vec<usize> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    let (cin, cout) = (a.first().copied().unwrap_or(256), a.get(1).copied().unwrap_or(128));
    let strips: Vec<usize> = if a.len() > 2 {
        a[2..].to_vec()
    } else {
        vec![0, 64, 32, 16, 8, 4]
    };
    let dev = Device::flex();
    if std::env::var("MATMUL").is_ok() {
        // The GEMM an im2col conv 256→128 k5 at 256×128 does: [128, 6400] × [6400, 32768].
        let (m, kk, n) = (128usize, 6400usize, 32768usize);
        let l = Tensor::<2>::random([m, kk], Distribution::Normal(0.0, 1.0), &dev);
        let r = Tensor::<2>::random([kk, n], Distribution::Normal(0.0, 1.0), &dev);
        let mut best = f64::MAX;
        for _ in 0..4 {
            let t = Instant::now();
            let y = l.clone().matmul(r.clone());
            let _ = y.slice([0..1, 0..1]).into_scalar::<f32>();
            best = best.min(t.elapsed().as_secs_f64());
        }
        let g = 2.0 * (m * kk * n) as f64 / 1e9;
        println!(
            "matmul {m}x{kk} · {kk}x{n}: {:.1} ms, {:.1} GFLOP/s",
            best * 1e3,
            g / best
        );
        return;
    }
    let (h, w, k) = (256usize, 128usize, 5usize);
    let p = k / 2;
    let x = Tensor::<4>::random([1, cin, h, w], Distribution::Normal(0.0, 1.0), &dev);
    let wt = Tensor::<4>::random([cout, cin, k, k], Distribution::Normal(0.0, 0.05), &dev);
    let b = Tensor::<1>::random([cout], Distribution::Normal(0.0, 0.05), &dev);
    let whole = |x: Tensor<4>| {
        conv2d(
            x,
            wt.clone(),
            Some(b.clone()),
            ConvOptions::new([1, 1], [p, p], [1, 1], 1),
        )
    };
    let strips_fn = |x: Tensor<4>, rows: usize| {
        let xp = x.pad((p, p, p, p), burn::tensor::ops::PadMode::Constant(0.0)); // [1, cin, h+2p, w+2p]
        let parts: Vec<Tensor<4>> = (0..h.div_ceil(rows))
            .map(|i| {
                let (r0, r1) = (i * rows, ((i + 1) * rows).min(h));
                let s = xp.clone().slice([0..1, 0..cin, r0..r1 + 2 * p, 0..w + 2 * p]);
                conv2d(
                    s,
                    wt.clone(),
                    Some(b.clone()),
                    ConvOptions::new([1, 1], [0, 0], [1, 1], 1),
                )
            })
            .collect();
        Tensor::cat(parts, 2)
    };
    let reference = whole(x.clone());
    let gflop = 2.0 * (cin * cout * k * k * h * w) as f64 / 1e9;
    for &rows in &strips {
        let run = || {
            if rows == 0 {
                whole(x.clone())
            } else {
                strips_fn(x.clone(), rows)
            }
        };
        let y = run();
        let diff = (y - reference.clone()).abs().max().into_scalar::<f32>();
        let mut best = f64::MAX;
        for _ in 0..3 {
            let t = Instant::now();
            let y = run();
            let _ = y.slice([0..1, 0..1, 0..1, 0..1]).into_scalar::<f32>();
            best = best.min(t.elapsed().as_secs_f64());
        }
        println!(
            "{cin}->{cout} k{k} {h}x{w} strip {rows:>3}: {:8.1} ms  {:6.1} GFLOP/s  max diff {diff:.2e}",
            best * 1e3,
            gflop / best
        );
    }
}
