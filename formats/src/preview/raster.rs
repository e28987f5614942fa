//! A small z-buffered triangle rasteriser with orthographic cameras and Lambert shading.
//!
//! Enough to see whether a body moves as a clip says: no textures, no anti-aliasing. Triangles are
//! shaded per face (two-sided, light from the camera), which shows the surface's shape without normals.

use glam::{Vec2, Vec3};

/// An RGB image with a depth buffer, row-major, (0, 0) at the top left.
#[derive(Clone, Debug)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    /// [H * W * 3] RGB bytes.
    pub rgb: Vec<u8>,
    /// [H * W] camera-space depth, larger = farther; `f32::INFINITY` where nothing was drawn.
    pub depth: Vec<f32>,
}

impl Image {
    pub fn new(width: usize, height: usize, background: [u8; 3]) -> Image {
        let mut rgb = Vec::with_capacity(width * height * 3);
        for _ in 0..width * height {
            rgb.extend_from_slice(&background);
        }
        Image {
            width,
            height,
            rgb,
            depth: vec![f32::INFINITY; width * height],
        }
    }

    fn put(&mut self, x: usize, y: usize, z: f32, c: [u8; 3]) {
        let i = y * self.width + x;
        if z < self.depth[i] {
            self.depth[i] = z;
            self.rgb[i * 3..i * 3 + 3].copy_from_slice(&c);
        }
    }

    /// Draw a 1-pixel line that ignores depth (ground lines, frame borders).
    pub fn line(&mut self, a: Vec2, b: Vec2, c: [u8; 3]) {
        let n = (b - a).abs().max_element().ceil().max(1.0) as usize;
        for i in 0..=n {
            let p = a + (b - a) * (i as f32 / n as f32);
            if p.x >= 0.0 && p.y >= 0.0 && (p.x as usize) < self.width && (p.y as usize) < self.height {
                let k = (p.y as usize * self.width + p.x as usize) * 3;
                self.rgb[k..k + 3].copy_from_slice(&c);
            }
        }
    }
}

/// An orthographic camera: looks along `forward`, `up` is screen-up, `centre` lands at the image centre,
/// `pixels_per_metre` sets the zoom.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    pub centre: Vec3,
    pub forward: Vec3,
    pub up: Vec3,
    pub pixels_per_metre: f32,
}

impl Camera {
    fn basis(&self) -> (Vec3, Vec3, Vec3) {
        let f = self.forward.normalize();
        let r = f.cross(self.up).normalize();
        let u = r.cross(f);
        (r, u, f)
    }

    /// Screen position (pixels) and depth of a world point.
    pub fn project(&self, p: Vec3, width: usize, height: usize) -> Vec3 {
        let (r, u, f) = self.basis();
        let d = p - self.centre;
        Vec3::new(
            width as f32 * 0.5 + d.dot(r) * self.pixels_per_metre,
            height as f32 * 0.5 - d.dot(u) * self.pixels_per_metre,
            d.dot(f),
        )
    }
}

/// Rasterise a triangle mesh. `vertices`: [V] world positions (metres); `triangles`: [T] vertex indices;
/// indices out of range are skipped rather than panicking.
pub fn render_mesh(img: &mut Image, cam: &Camera, vertices: &[Vec3], triangles: &[[u32; 3]], base: [f32; 3]) {
    let (w, h) = (img.width, img.height);
    let screen: Vec<Vec3> = vertices.iter().map(|&p| cam.project(p, w, h)).collect();
    let (_, _, fwd) = cam.basis();
    for t in triangles {
        let Some([a, b, c]) = t
            .iter()
            .map(|&i| screen.get(i as usize).copied())
            .collect::<Option<Vec<_>>>()
            .map(|v| [v[0], v[1], v[2]])
        else {
            continue;
        };
        let n = (vertices[t[1] as usize] - vertices[t[0] as usize])
            .cross(vertices[t[2] as usize] - vertices[t[0] as usize]);
        let len = n.length();
        if len < 1e-20 || !len.is_finite() {
            continue;
        }
        // Two-sided Lambert with the light at the camera, plus ambient so silhouettes stay readable.
        let shade = 0.25 + 0.75 * (n / len).dot(fwd).abs();
        let col = [
            (base[0] * shade * 255.0) as u8,
            (base[1] * shade * 255.0) as u8,
            (base[2] * shade * 255.0) as u8,
        ];
        fill_triangle(img, a, b, c, col);
    }
}

fn fill_triangle(img: &mut Image, a: Vec3, b: Vec3, c: Vec3, col: [u8; 3]) {
    let area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    if area.abs() < 1e-12 {
        return;
    }
    let x0 = a.x.min(b.x).min(c.x).floor().max(0.0) as usize;
    let x1 = (a.x.max(b.x).max(c.x).ceil() as isize).min(img.width as isize - 1);
    let y0 = a.y.min(b.y).min(c.y).floor().max(0.0) as usize;
    let y1 = (a.y.max(b.y).max(c.y).ceil() as isize).min(img.height as isize - 1);
    if x1 < 0 || y1 < 0 {
        return;
    }
    for y in y0..=y1 as usize {
        for x in x0..=x1 as usize {
            let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
            // Barycentric weights by edge functions, normalised by the signed area (either winding).
            let w0 = ((b.x - px) * (c.y - py) - (b.y - py) * (c.x - px)) / area;
            let w1 = ((c.x - px) * (a.y - py) - (c.y - py) * (a.x - px)) / area;
            let w2 = 1.0 - w0 - w1;
            if w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0 {
                img.put(x, y, w0 * a.z + w1 * b.z + w2 * c.z, col);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearer_triangle_wins_and_coverage_is_right() {
        let mut img = Image::new(64, 64, [0, 0, 0]);
        let cam = Camera {
            centre: Vec3::ZERO,
            forward: -Vec3::Z,
            up: Vec3::Y,
            pixels_per_metre: 32.0,
        };
        // A far red square (z = -1) and a near green triangle (z = 0) over its lower-left half.
        let v = [
            Vec3::new(-0.5, -0.5, -1.0),
            Vec3::new(0.5, -0.5, -1.0),
            Vec3::new(0.5, 0.5, -1.0),
            Vec3::new(-0.5, 0.5, -1.0),
            Vec3::new(-0.5, -0.5, 0.0),
            Vec3::new(0.5, -0.5, 0.0),
            Vec3::new(-0.5, 0.5, 0.0),
        ];
        render_mesh(&mut img, &cam, &v, &[[0, 1, 2], [0, 2, 3]], [1.0, 0.0, 0.0]);
        render_mesh(&mut img, &cam, &v, &[[4, 5, 6], [4, 9, 6]], [0.0, 1.0, 0.0]);
        let px = |x: usize, y: usize| &img.rgb[(y * 64 + x) * 3..(y * 64 + x) * 3 + 3];
        assert_eq!(px(24, 40), &[0, 255, 0]); // lower left: the near triangle
        assert_eq!(px(40, 24), &[255, 0, 0]); // upper right: only the square
        assert_eq!(px(2, 2), &[0, 0, 0]); // outside both
        let covered = img.depth.iter().filter(|d| d.is_finite()).count();
        assert!((covered as i32 - 32 * 32).abs() < 70, "{covered}");
    }
}
