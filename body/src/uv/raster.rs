//! Rasterisation of per-vertex values into the atlas under a garment's mask, and inpainting.
//!
//! A [`RasterPlan`] is the linear map from a garment's vertex values to its UV image at one resolution:
//! every pixel whose centre lies inside a garment face (or within one pixel of one, where the face's
//! linear interpolation is extended so bilinear reads at boundary vertices stay exact) is a fixed
//! barycentric combination of three vertices. Pixels enclosed by the mask that no face reaches are
//! holes, filled by harmonic inpainting (the paper uses RBF interpolation; both are smooth fills that
//! keep the known pixels). Everything outside the mask is 0.

use glam::Vec2;

use crate::garment::Garment;
use crate::uv::UvImage;
use crate::uv::atlas::{HALF, HEIGHT, NO_HALF, UvAtlas};

/// How far outside a face (pixels) its interpolation is extended.
const EXTEND: f32 = 1.0;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tap {
    /// Pixel index `y * W + x`.
    pub pixel: u32,
    /// Garment vertices and barycentric weights (negative when extended past an edge).
    pub verts: [u32; 3],
    pub bary: [f32; 3],
}

#[derive(Clone, Debug)]
pub struct RasterPlan {
    pub height: usize,
    pub width: usize,
    pub taps: Vec<Tap>,
    /// Pixels inside the mask that no face reaches.
    pub holes: Vec<u32>,
    /// [H * W] 1 inside the garment.
    pub mask: Vec<f32>,
    /// [N][2] each garment vertex's UV (pixel coordinates) in the front and back half, NaN if none.
    pub vertex_px: Vec<[Vec2; 2]>,
}

/// Distance from `c` to triangle `p` (0 inside) and the barycentrics of `c` (unclamped).
fn tri_distance(p: [Vec2; 3], c: Vec2) -> (f32, [f32; 3]) {
    let area = (p[1] - p[0]).perp_dot(p[2] - p[0]);
    let w0 = (p[1] - c).perp_dot(p[2] - c) / area;
    let w1 = (p[2] - c).perp_dot(p[0] - c) / area;
    let w = [w0, w1, 1.0 - w0 - w1];
    if w.iter().all(|x| *x >= 0.0) {
        return (0.0, w);
    }
    let seg = |a: Vec2, b: Vec2| {
        let d = b - a;
        let t = ((c - a).dot(d) / d.length_squared().max(1e-12)).clamp(0.0, 1.0);
        c.distance(a + d * t)
    };
    (seg(p[0], p[1]).min(seg(p[1], p[2])).min(seg(p[2], p[0])), w)
}

impl RasterPlan {
    /// The plan of garment `g` on `atlas` at `height × width` (a pyramid resolution, 2:1).
    pub fn new(atlas: &UvAtlas, g: &Garment, height: usize, width: usize) -> RasterPlan {
        let scale = height as f32 / HEIGHT as f32;
        let half_rows = (HALF as f32 * scale) as usize;
        let mut best = vec![(f32::INFINITY, 0u32, [0f32; 3]); height * width];
        let mut vertex_px = vec![[Vec2::NAN; 2]; g.num_vertices()];
        for (f, tri) in g.faces.iter().enumerate() {
            let half = atlas.face_half[g.topology_faces[f] as usize];
            if half == NO_HALF {
                continue;
            }
            let p = tri.map(|v| atlas.corner_px(half, g.vertices[v as usize], height, width));
            for (k, &v) in tri.iter().enumerate() {
                vertex_px[v as usize][half as usize] = p[k];
            }
            // Faces thinner than a hundredth of a pixel carry no pixel of their own, and extending
            // their interpolation would divide by almost nothing.
            if (p[1] - p[0]).perp_dot(p[2] - p[0]).abs() < 0.02 * scale * scale {
                continue;
            }
            // Stay inside this face's half: extension never bleeds into the other half.
            let (r0, r1) = (half as usize * half_rows, (half as usize + 1) * half_rows);
            let lo = p[0].min(p[1]).min(p[2]) - Vec2::splat(EXTEND + 0.5);
            let hi = p[0].max(p[1]).max(p[2]) + Vec2::splat(EXTEND + 0.5);
            let (x0, x1) = (lo.x.floor().max(0.0) as usize, (hi.x.ceil() as usize).min(width));
            let (y0, y1) = ((lo.y.floor().max(0.0) as usize).max(r0), (hi.y.ceil() as usize).min(r1));
            for y in y0..y1 {
                for x in x0..x1 {
                    let (d, w) = tri_distance(p, Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
                    let b = &mut best[y * width + x];
                    if d <= EXTEND && d < b.0 {
                        *b = (d, f as u32, w);
                    }
                }
            }
        }
        let mut mask = vec![0f32; height * width];
        let mut taps = Vec::new();
        for (i, (d, f, w)) in best.iter().enumerate() {
            if d.is_finite() {
                mask[i] = 1.0;
                taps.push(Tap {
                    pixel: i as u32,
                    verts: g.faces[*f as usize],
                    bary: *w,
                });
            }
        }
        let holes = enclosed(&mask, height, width, half_rows);
        for &h in &holes {
            mask[h as usize] = 1.0;
        }
        RasterPlan {
            height,
            width,
            taps,
            holes,
            mask,
            vertex_px,
        }
    }

    /// Rasterise per-vertex values `values` [N, C] (row-major) into a `[H, W, C]` image.
    pub fn rasterize(&self, values: &[f32], channels: usize) -> UvImage {
        let mut img = UvImage::new(self.height, self.width, channels);
        img.mask.clone_from(&self.mask);
        for t in &self.taps {
            let o = t.pixel as usize * channels;
            for c in 0..channels {
                img.data[o + c] = (0..3)
                    .map(|k| values[t.verts[k] as usize * channels + c] * t.bary[k])
                    .sum();
            }
        }
        inpaint(&mut img, &self.holes);
        img
    }
}

/// Background pixels not reachable from the half's border through background: holes in the mask.
fn enclosed(mask: &[f32], h: usize, w: usize, half_rows: usize) -> Vec<u32> {
    let mut seen = vec![false; h * w];
    let mut stack = Vec::new();
    for half in 0..h / half_rows.max(1) {
        let (r0, r1) = (half * half_rows, (half + 1) * half_rows);
        for y in r0..r1 {
            for x in 0..w {
                if (y == r0 || y == r1 - 1 || x == 0 || x == w - 1) && mask[y * w + x] == 0.0 && !seen[y * w + x] {
                    seen[y * w + x] = true;
                    stack.push((y, x));
                }
            }
        }
        while let Some((y, x)) = stack.pop() {
            let mut go = |yy: usize, xx: usize| {
                let i = yy * w + xx;
                if !seen[i] && mask[i] == 0.0 {
                    seen[i] = true;
                    stack.push((yy, xx));
                }
            };
            if y > r0 {
                go(y - 1, x);
            }
            if y + 1 < r1 {
                go(y + 1, x);
            }
            if x > 0 {
                go(y, x - 1);
            }
            if x + 1 < w {
                go(y, x + 1);
            }
        }
    }
    (0..h * w)
        .filter(|&i| mask[i] == 0.0 && !seen[i])
        .map(|i| i as u32)
        .collect()
}

/// Harmonic fill of `holes`: first grown inward from the known pixels (mean of known 4-neighbours),
/// then relaxed by Jacobi sweeps of the Laplace equation with the known pixels fixed.
pub fn inpaint(img: &mut UvImage, holes: &[u32]) {
    if holes.is_empty() {
        return;
    }
    let (h, w, c) = (img.height, img.width, img.channels);
    let mut known: Vec<bool> = img.mask.iter().map(|m| *m > 0.0).collect();
    holes.iter().for_each(|&i| known[i as usize] = false);
    let nbrs = |i: usize| {
        let (y, x) = (i / w, i % w);
        [
            (y > 0).then(|| i - w),
            (y + 1 < h).then(|| i + w),
            (x > 0).then(|| i - 1),
            (x + 1 < w).then(|| i + 1),
        ]
    };
    let mut left: Vec<u32> = holes.to_vec();
    while !left.is_empty() {
        let mut next = Vec::new();
        let mut filled = Vec::new();
        for &i in &left {
            let mut acc = vec![0f32; c];
            let mut n = 0;
            for j in nbrs(i as usize).into_iter().flatten() {
                if known[j] {
                    n += 1;
                    acc.iter_mut()
                        .zip(&img.data[j * c..(j + 1) * c])
                        .for_each(|(a, v)| *a += v);
                }
            }
            if n > 0 {
                filled.push((i, acc.into_iter().map(|a| a / n as f32).collect::<Vec<_>>()));
            } else {
                next.push(i);
            }
        }
        if filled.is_empty() {
            break;
        }
        for (i, v) in filled {
            img.data[i as usize * c..(i as usize + 1) * c].copy_from_slice(&v);
            known[i as usize] = true;
        }
        left = next;
    }
    for _ in 0..30 {
        for &i in holes {
            let mut acc = vec![0f32; c];
            let mut n = 0;
            for j in nbrs(i as usize).into_iter().flatten() {
                if img.mask[j] > 0.0 {
                    n += 1;
                    acc.iter_mut()
                        .zip(&img.data[j * c..(j + 1) * c])
                        .for_each(|(a, v)| *a += v);
                }
            }
            if n > 0 {
                let o = i as usize * c;
                img.data[o..o + c]
                    .iter_mut()
                    .zip(&acc)
                    .for_each(|(v, a)| *v = a / n as f32);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Background that reaches the border only by going up from it is not a hole: a column of
    /// background open at the bottom edge, walled in by the garment on every other side. And a
    /// pixel walled in all round is one. (A flood fill that never stepped up passed every test
    /// before: cargo-mutants, session 24.)
    #[test]
    fn only_background_cut_off_from_the_border_is_a_hole() {
        #[rustfmt::skip]
        let column = [
            1.0, 1.0, 1.0,
            1.0, 0.0, 1.0,
            1.0, 0.0, 1.0,
            1.0, 0.0, 1.0,
        ];
        assert_eq!(enclosed(&column, 4, 3, 4), Vec::<u32>::new());
        #[rustfmt::skip]
        let ring = [
            0.0, 0.0, 0.0, 0.0,
            0.0, 1.0, 1.0, 1.0,
            0.0, 1.0, 0.0, 1.0,
            0.0, 1.0, 1.0, 1.0,
        ];
        assert_eq!(enclosed(&ring, 4, 4, 4), vec![10]);
        // The same column open at the top edge of the lower half (rows 4..8 of two halves of 4):
        // each half's own edges are its border.
        let mut two = [1.0f32; 24];
        for y in [4, 5, 6] {
            two[y * 3 + 1] = 0.0;
        }
        assert_eq!(enclosed(&two, 8, 3, 4), Vec::<u32>::new());
    }

    /// A hole whose four neighbours are known takes their mean, in every channel.
    #[test]
    fn a_hole_takes_the_mean_of_its_known_neighbours() {
        let mut img = UvImage {
            height: 3,
            width: 3,
            channels: 2,
            data: vec![0.0; 18],
            mask: vec![1.0; 9],
        };
        img.mask[4] = 0.0;
        // Up, left, right, down of the centre: 1, 3, 4, 2 in channel 0; ten times that in channel 1.
        for (i, v) in [(1, 1.0), (3, 3.0), (5, 4.0), (7, 2.0)] {
            img.data[i * 2] = v;
            img.data[i * 2 + 1] = 10.0 * v;
        }
        inpaint(&mut img, &[4]);
        assert_eq!(&img.data[8..10], &[2.5, 25.0]);
    }
}
