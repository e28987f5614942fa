//! Where a ConvNeXt block's time goes on burn-flex (notes/model-perf.md): each op of
//! `ConvNextBlock::forward_ops` timed alone (and the fused `forward`, notes/model-perf.md) at the VAE_norm decoder's high-resolution widths, best of 3.
//! `RAYON_NUM_THREADS=2 cargo run --release -p drape-model --example block_parts -- [C H W]...`
use std::time::Instant;

use burn::prelude::*;
use burn::tensor::Distribution;
use drape_model::activation::gelu;
use drape_model::block::ConvNextBlockConfig;

fn time(mut f: impl FnMut() -> f32) -> f64 {
    f();
    let mut best = f64::MAX;
    for _ in 0..3 {
        let t = Instant::now();
        std::hint::black_box(f());
        best = best.min(t.elapsed().as_secs_f64());
    }
    best * 1e3
}

/// Forces the lazy tensor to be computed.
fn done<const D: usize>(t: Tensor<D>) -> f32 {
    t.slice(std::array::from_fn::<_, D, _>(|_| 0..1)).into_scalar::<f32>()
}

fn main() {
    // `--fused`: time only the fused block (for a profiler).
    let fused_only = std::env::args().any(|a| a == "--fused");
    let a: Vec<usize> = std::env::args()
        .skip(1)
        .filter(|a| a != "--fused")
        .map(|s| s.parse().unwrap())
        .collect();
    let shapes: Vec<[usize; 3]> = if a.is_empty() {
        vec![[32, 512, 256], [64, 256, 128], [128, 128, 64]]
    } else {
        a.chunks(3).map(|c| [c[0], c[1], c[2]]).collect()
    };
    drape_model::backend::keep_large_buffers(); // as the `drape` binary runs the model
    let dev = Device::flex();
    println!("C x H x W        fused  block  dwconv  permute  norm  linear1  gelu  linear2  permute+scale+add  (ms)");
    for [c, h, w] in shapes {
        let block = ConvNextBlockConfig::new(c, 7).init(&dev);
        let x = Tensor::<4>::random([1, c, h, w], Distribution::Normal(0.0, 1.0), &dev);
        let fused = time(|| done(block.forward(x.clone())));
        if fused_only {
            println!("{c:>3} x {h:>3} x {w:>3}  {fused:6.1}");
            continue;
        }
        let whole = time(|| done(block.forward_ops(x.clone())));
        let dw = block.dwconv.forward(x.clone());
        let t_dw = time(|| done(block.dwconv.forward(x.clone())));
        let cl = dw.clone().permute([0, 2, 3, 1]);
        let t_perm = time(|| done(dw.clone().permute([0, 2, 3, 1]) + 0.0));
        let n = block.norm.forward(cl.clone());
        let t_norm = time(|| done(block.norm.forward(cl.clone())));
        let l1 = block.pwconv1.forward(n.clone());
        let t_l1 = time(|| done(block.pwconv1.forward(n.clone())));
        let g = gelu(l1.clone());
        let t_gelu = time(|| done(gelu(l1.clone())));
        let l2 = block.pwconv2.forward(g.clone());
        let t_l2 = time(|| done(block.pwconv2.forward(g.clone())));
        let scale = block.layer_scale.val().unsqueeze::<4>();
        let t_tail = time(|| done(x.clone() + l2.clone().permute([0, 3, 1, 2]) * scale.clone()));
        println!(
            "{c:>3} x {h:>3} x {w:>3}  {fused:6.1} {whole:7.1} {t_dw:7.1} {t_perm:8.1} {t_norm:5.1} {t_l1:8.1} {t_gelu:5.1} {t_l2:8.1} {t_tail:12.1}"
        );
    }
}
