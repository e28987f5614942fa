//! UV image → per-vertex values, at any pyramid resolution.
//!
//! [`bilinear`] reads each vertex's UV (mask-weighted bilinear, seam copies averaged). [`least_squares`]
//! inverts the rasterisation instead: it finds the vertex values whose rasterisation at this resolution
//! best matches the image (conjugate gradients on the normal equations, with a weak pull towards the
//! bilinear reading so vertices no pixel sees stay defined). At 512 × 256 it returns the rasterised
//! values to float precision; at lower resolutions it lowers the error where faces span several pixels.

use glam::Vec2;

use crate::uv::{RasterPlan, UvImage};

/// Mask-weighted bilinear read at pixel coordinates `p` inside rows `r0..r1`; `None` off the mask.
fn sample(img: &UvImage, p: Vec2, r0: usize, r1: usize, out: &mut [f32]) -> bool {
    let (x, y) = (p.x - 0.5, p.y - 0.5);
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let mut wsum = 0.0;
    out.iter_mut().for_each(|v| *v = 0.0);
    for (dy, wy) in [(0, 1.0 - fy), (1, fy)] {
        for (dx, wx) in [(0, 1.0 - fx), (1, fx)] {
            let (xi, yi) = (x0 as i64 + dx, y0 as i64 + dy);
            if xi < 0 || yi < r0 as i64 || xi >= img.width as i64 || yi >= r1 as i64 {
                continue;
            }
            let i = yi as usize * img.width + xi as usize;
            let w = wx * wy * img.mask[i];
            if w > 0.0 {
                wsum += w;
                for (o, v) in out.iter_mut().zip(img.px(yi as usize, xi as usize)) {
                    *o += w * v;
                }
            }
        }
    }
    if wsum <= 1e-6 {
        // Off the mask: the nearest mask pixel within 3 pixels.
        let (cx, cy) = (p.x.floor() as i64, p.y.floor() as i64);
        let mut best: Option<(f32, usize)> = None;
        for yy in (cy - 3).max(r0 as i64)..(cy + 4).min(r1 as i64) {
            for xx in (cx - 3).max(0)..(cx + 4).min(img.width as i64) {
                let i = yy as usize * img.width + xx as usize;
                let d = Vec2::new(xx as f32 + 0.5, yy as f32 + 0.5).distance(p);
                if img.mask[i] > 0.0 && best.is_none_or(|b| d < b.0) {
                    best = Some((d, i));
                }
            }
        }
        let Some((_, i)) = best else { return false };
        out.copy_from_slice(&img.data[i * img.channels..(i + 1) * img.channels]);
        return true;
    }
    out.iter_mut().for_each(|v| *v /= wsum);
    true
}

/// [N, C] per-vertex values read bilinearly at each vertex's UV(s), seam copies averaged. Vertices with no
/// readable UV get NaN.
pub fn bilinear(plan: &RasterPlan, img: &UvImage) -> Vec<f32> {
    let c = img.channels;
    let half_rows = img.height / 2;
    let mut out = vec![f32::NAN; plan.vertex_px.len() * c];
    let mut tmp = vec![0f32; c];
    for (v, uvs) in plan.vertex_px.iter().enumerate() {
        let mut acc = vec![0f32; c];
        let mut n = 0;
        for (half, p) in uvs.iter().enumerate() {
            if p.is_finite() && sample(img, *p, half * half_rows, (half + 1) * half_rows, &mut tmp) {
                acc.iter_mut().zip(&tmp).for_each(|(a, t)| *a += t);
                n += 1;
            }
        }
        if n > 0 {
            for k in 0..c {
                out[v * c + k] = acc[k] / n as f32;
            }
        }
    }
    out
}

/// [N, C] per-vertex values that best rasterise to `img` under `plan` (same resolution).
pub fn least_squares(plan: &RasterPlan, img: &UvImage) -> Vec<f32> {
    let c = img.channels;
    let n = plan.vertex_px.len();
    let prior = bilinear(plan, img);
    let x0: Vec<f32> = prior.iter().map(|v| if v.is_finite() { *v } else { 0.0 }).collect();
    // Pull weight: small next to a pixel's weight, so the image decides wherever pixels see a vertex.
    let lambda = 1e-3f32;
    let taps: Vec<_> = plan.taps.iter().filter(|t| img.mask[t.pixel as usize] > 0.0).collect();
    let apply = |x: &[f32], out: &mut [f32]| {
        // out = (AᵀA + λI) x, all channels at once.
        out.iter_mut().zip(x).for_each(|(o, xi)| *o = lambda * xi);
        for t in &taps {
            for ch in 0..c {
                let ax: f32 = (0..3).map(|k| t.bary[k] * x[t.verts[k] as usize * c + ch]).sum();
                for k in 0..3 {
                    out[t.verts[k] as usize * c + ch] += t.bary[k] * ax;
                }
            }
        }
    };
    let mut b: Vec<f32> = x0.iter().map(|v| lambda * v).collect();
    for t in &taps {
        let px = img.px(t.pixel as usize / img.width, t.pixel as usize % img.width);
        for ch in 0..c {
            for k in 0..3 {
                b[t.verts[k] as usize * c + ch] += t.bary[k] * px[ch];
            }
        }
    }
    // Conjugate gradients from the bilinear reading.
    let mut x = x0.clone();
    let mut ax = vec![0f32; n * c];
    apply(&x, &mut ax);
    let mut r: Vec<f32> = b.iter().zip(&ax).map(|(b, a)| b - a).collect();
    let mut p = r.clone();
    let mut rr: f64 = r.iter().map(|v| f64::from(*v) * f64::from(*v)).sum();
    let b2: f64 = b.iter().map(|v| f64::from(*v) * f64::from(*v)).sum::<f64>().max(1e-30);
    let mut ap = vec![0f32; n * c];
    for _ in 0..400 {
        if rr <= 1e-14 * b2 {
            break;
        }
        apply(&p, &mut ap);
        let pap: f64 = p.iter().zip(&ap).map(|(a, b)| f64::from(*a) * f64::from(*b)).sum();
        if pap <= 0.0 {
            break;
        }
        let alpha = (rr / pap) as f32;
        x.iter_mut().zip(&p).for_each(|(x, p)| *x += alpha * p);
        r.iter_mut().zip(&ap).for_each(|(r, a)| *r -= alpha * a);
        let rr2: f64 = r.iter().map(|v| f64::from(*v) * f64::from(*v)).sum();
        let beta = (rr2 / rr) as f32;
        p.iter_mut().zip(&r).for_each(|(p, r)| *p = r + beta * *p);
        rr = rr2;
    }
    x
}

/// Mesh → UV → mesh errors of one garment at one resolution, metres.
#[derive(Clone, Copy, Debug)]
pub struct RoundTrip {
    pub height: usize,
    pub width: usize,
    pub bilinear_mean: f32,
    pub bilinear_max: f32,
    pub lsq_mean: f32,
    pub lsq_max: f32,
}

/// Rasterise `positions` [N] at 512 × 256, downscale to every pyramid resolution and reconstruct there.
pub fn roundtrip(atlas: &crate::uv::UvAtlas, g: &crate::garment::Garment, positions: &[glam::Vec3]) -> Vec<RoundTrip> {
    let vals: Vec<f32> = positions.iter().flat_map(|p| p.to_array()).collect();
    let (h0, w0) = UvImage::LEVELS[0];
    let full = RasterPlan::new(atlas, g, h0, w0).rasterize(&vals, 3);
    let err = |rec: &[f32]| {
        let d: Vec<f32> = positions
            .iter()
            .enumerate()
            .map(|(i, p)| p.distance(glam::Vec3::new(rec[i * 3], rec[i * 3 + 1], rec[i * 3 + 2])))
            .map(|d| if d.is_finite() { d } else { f32::INFINITY })
            .collect();
        (
            d.iter().sum::<f32>() / d.len().max(1) as f32,
            d.iter().copied().fold(0.0, f32::max),
        )
    };
    UvImage::LEVELS
        .iter()
        .map(|&(h, w)| {
            let plan = RasterPlan::new(atlas, g, h, w);
            let img = if h == h0 {
                full.clone()
            } else {
                crate::uv::resample::downscale(&full, h, w)
            };
            let (bm, bx) = err(&bilinear(&plan, &img));
            let (lm, lx) = err(&least_squares(&plan, &img));
            RoundTrip {
                height: h,
                width: w,
                bilinear_mean: bm,
                bilinear_max: bx,
                lsq_mean: lm,
                lsq_max: lx,
            }
        })
        .collect()
}
