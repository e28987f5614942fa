//! Pictures of an atlas for people: the rest surface's position as colour with the mesh edges drawn
//! over it, and the per-face distortion as a heat map.

use glam::{Vec2, Vec3};

use crate::uv::UvImage;
use crate::uv::atlas::{NO_HALF, UvAtlas, for_each_pixel, singular_values};

/// What [`preview`] colours faces by.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PreviewKind {
    /// Rest position in the box −0.7..0.7 × 0..1.7 × −0.4..0.4 m as RGB, edges darkened.
    Position,
    /// σ₁/σ₂ of each face's 3D → image map on a log scale: 1 blue, 2 green, 4 yellow, 8 and more red.
    Anisotropy,
}

/// An RGB picture (values 0..1, mask = covered) of `atlas` at `scale` × 512 × 256 over the surface
/// `rest` [V], `faces` [F].
pub fn preview(atlas: &UvAtlas, rest: &[Vec3], faces: &[[u32; 3]], scale: usize, kind: PreviewKind) -> UvImage {
    let (h, w) = (512 * scale, 256 * scale);
    let mut img = UvImage::new(h, w, 3);
    let lo = Vec3::new(-0.7, 0.0, -0.4);
    let hi = Vec3::new(0.7, 1.7, 0.4);
    for (f, tri) in faces.iter().enumerate() {
        let half = atlas.face_half[f];
        if half == NO_HALF {
            continue;
        }
        let p = tri.map(|v| atlas.corner_px(half, v, h, w));
        let q = tri.map(|v| rest[v as usize]);
        let heat = singular_values(q[0], q[1], q[2], p)
            .map_or(Vec3::ZERO, |(s1, s2)| colormap((s1 / s2.max(1e-12)).log2() / 3.0));
        for_each_pixel(p, |x, y, b| {
            let i = y * w + x;
            let c = match kind {
                PreviewKind::Position => {
                    ((q[0] * b[0] + q[1] * b[1] + q[2] * b[2] - lo) / (hi - lo)).clamp(Vec3::ZERO, Vec3::ONE)
                }
                PreviewKind::Anisotropy => heat,
            };
            img.data[i * 3..i * 3 + 3].copy_from_slice(&c.to_array());
            img.mask[i] = 1.0;
        });
    }
    if kind == PreviewKind::Position {
        for (f, tri) in faces.iter().enumerate() {
            let half = atlas.face_half[f];
            if half == NO_HALF {
                continue;
            }
            for k in 0..3 {
                let (a, b) = (
                    atlas.corner_px(half, tri[k], h, w),
                    atlas.corner_px(half, tri[(k + 1) % 3], h, w),
                );
                line(&mut img, a, b);
            }
        }
    }
    img
}

/// Darken the pixels along segment `a b` (pixel coordinates).
fn line(img: &mut UvImage, a: Vec2, b: Vec2) {
    let n = (a.distance(b) * 2.0).ceil().max(1.0) as usize;
    for s in 0..=n {
        let p = a.lerp(b, s as f32 / n as f32);
        let (x, y) = (p.x.floor() as i64, p.y.floor() as i64);
        if x < 0 || y < 0 || x >= img.width as i64 || y >= img.height as i64 {
            continue;
        }
        let i = y as usize * img.width + x as usize;
        img.data[i * 3..i * 3 + 3].iter_mut().for_each(|c| *c *= 0.75);
        img.mask[i] = 1.0;
    }
}

/// 0 blue → ⅓ green → ⅔ yellow → 1 red.
fn colormap(t: f32) -> Vec3 {
    let stops = [
        Vec3::new(0.2, 0.3, 0.9),
        Vec3::new(0.2, 0.8, 0.3),
        Vec3::new(0.95, 0.9, 0.2),
        Vec3::new(0.9, 0.15, 0.1),
    ];
    let t = t.clamp(0.0, 1.0) * 3.0;
    let i = (t.floor() as usize).min(2);
    stops[i].lerp(stops[i + 1], t - i as f32)
}
