//! The pyramid's lower resolutions (DESIGN.md §2): fill the background by nearest neighbour, resize
//! bicubically, multiply by the downscaled mask. Each half is resized on its own so front and back
//! never mix.

use std::collections::VecDeque;

use crate::uv::UvImage;

/// Keys' cubic convolution kernel, a = −0.5 (Catmull–Rom-like; the usual "bicubic").
fn cubic(x: f32) -> f32 {
    let a = -0.5;
    let x = x.abs();
    if x <= 1.0 {
        ((a + 2.0) * x - (a + 3.0)) * x * x + 1.0
    } else if x < 2.0 {
        ((a * x - 5.0 * a) * x + 8.0 * a) * x - 4.0 * a
    } else {
        0.0
    }
}

/// Separable bicubic weights for shrinking `n_in` samples to `n_out` (the kernel stretched by the
/// factor, as antialiased resizers do): per output sample, (first input index, weights).
fn weights(n_in: usize, n_out: usize) -> Vec<(usize, Vec<f32>)> {
    let f = n_in as f32 / n_out as f32;
    let support = 2.0 * f.max(1.0);
    (0..n_out)
        .map(|o| {
            let centre = (o as f32 + 0.5) * f - 0.5;
            let lo = (centre - support).floor().max(0.0) as usize;
            let hi = ((centre + support).ceil() as usize).min(n_in - 1);
            let mut w: Vec<f32> = (lo..=hi).map(|i| cubic((i as f32 - centre) / f.max(1.0))).collect();
            let s: f32 = w.iter().sum();
            w.iter_mut().for_each(|x| *x /= s);
            (lo, w)
        })
        .collect()
}

/// Fill every background pixel with the value of a nearest mask pixel (breadth-first, 4-connected),
/// within rows `r0..r1`.
fn nearest_fill(img: &mut UvImage, r0: usize, r1: usize) {
    let (w, c) = (img.width, img.channels);
    let mut done = vec![false; img.height * w];
    let mut q = VecDeque::new();
    for y in r0..r1 {
        for x in 0..w {
            if img.mask[y * w + x] > 0.0 {
                done[y * w + x] = true;
                q.push_back(y * w + x);
            }
        }
    }
    while let Some(i) = q.pop_front() {
        let (y, x) = (i / w, i % w);
        let mut go = |j: usize| {
            if !done[j] {
                done[j] = true;
                let (a, b) = (i * c, j * c);
                for k in 0..c {
                    img.data[b + k] = img.data[a + k];
                }
                q.push_back(j);
            }
        };
        if y > r0 {
            go(i - w);
        }
        if y + 1 < r1 {
            go(i + w);
        }
        if x > 0 {
            go(i - 1);
        }
        if x + 1 < w {
            go(i + 1);
        }
    }
}

/// Downscale a 2-half UV image to `height × width` (both halves keep their square shape).
pub fn downscale(src: &UvImage, height: usize, width: usize) -> UvImage {
    let (hs, ws, c) = (src.height, src.width, src.channels);
    let mut filled = src.clone();
    let (half_in, half_out) = (hs / 2, height / 2);
    let mut out = UvImage::new(height, width, c);
    let wx = weights(ws, width);
    let wy = weights(half_in, half_out);
    let fy = half_in / half_out.max(1);
    let fx = ws / width.max(1);
    for half in 0..2 {
        let (r0, r1) = (half * half_in, (half + 1) * half_in);
        nearest_fill(&mut filled, r0, r1);
        // Horizontal pass: [half_in, width, C].
        let mut tmp = vec![0f32; half_in * width * c];
        for y in 0..half_in {
            for (xo, (lo, w)) in wx.iter().enumerate() {
                for (k, wk) in w.iter().enumerate() {
                    let s = ((r0 + y) * ws + lo + k) * c;
                    for ch in 0..c {
                        tmp[(y * width + xo) * c + ch] += filled.data[s + ch] * wk;
                    }
                }
            }
        }
        // Vertical pass into the output half.
        for (yo, (lo, w)) in wy.iter().enumerate() {
            let row = half * half_out + yo;
            for x in 0..width {
                for (k, wk) in w.iter().enumerate() {
                    for ch in 0..c {
                        out.data[(row * width + x) * c + ch] += tmp[((lo + k) * width + x) * c + ch] * wk;
                    }
                }
                // The downscaled mask: a pixel is in the garment when any source pixel under it is.
                let any = (0..fy).any(|dy| (0..fx).any(|dx| src.mask[(r0 + yo * fy + dy) * ws + x * fx + dx] > 0.0));
                out.mask[row * width + x] = if any { 1.0 } else { 0.0 };
            }
        }
        let _ = r1;
    }
    for (i, m) in out.mask.iter().enumerate() {
        if *m == 0.0 {
            out.data[i * c..(i + 1) * c].iter_mut().for_each(|v| *v = 0.0);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cubic_kernel_interpolates() {
        assert_eq!(cubic(0.0), 1.0);
        assert!(cubic(1.0).abs() < 1e-7 && cubic(2.0).abs() < 1e-7);
        // Partition of unity at any phase.
        for t in [0.1f32, 0.37, 0.5] {
            let s: f32 = (-2..=2).map(|k| cubic(k as f32 - t)).sum();
            assert!((s - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn linear_ramp_survives_downscaling() {
        // A full-mask linear ramp downscales to the ramp sampled at the new pixel centres (cubic kernels
        // reproduce linear functions away from the border).
        let (h, w) = (64, 32);
        let mut img = UvImage::new(h, w, 1);
        for y in 0..h {
            for x in 0..w {
                img.data[y * w + x] = x as f32 + 0.5;
                img.mask[y * w + x] = 1.0;
            }
        }
        let d = downscale(&img, 16, 8);
        for y in 0..16 {
            for x in 2..6 {
                let want = (x as f32 + 0.5) * 4.0;
                assert!(
                    (d.data[y * 8 + x] - want).abs() < 1e-3,
                    "{y} {x}: {}",
                    d.data[y * 8 + x]
                );
            }
        }
        assert!(d.mask.iter().all(|m| *m == 1.0));
    }
}
