//! Small geometric kernels: closest point on a triangle, triangle normals and areas.

use glam::Vec3;

/// Closest point on triangle (a, b, c) to p, as barycentric weights (u, v, w), u + v + w = 1,
/// point = u·a + v·b + w·c. Region tests after Ericson, "Real-Time Collision Detection" §5.1.5.
pub fn closest_on_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return Vec3::new(1.0, 0.0, 0.0);
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return Vec3::new(0.0, 1.0, 0.0);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return Vec3::new(1.0 - v, v, 0.0);
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return Vec3::new(0.0, 0.0, 1.0);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return Vec3::new(1.0 - w, 0.0, w);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return Vec3::new(0.0, 1.0 - w, w);
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    Vec3::new(1.0 - v - w, v, w)
}

/// Area-weighted unit vertex normals: the body crate's, so garment and collider normals agree.
pub use drape_body::garment::mesh::vertex_normals;

pub fn triangle_area(a: Vec3, b: Vec3, c: Vec3) -> f32 {
    0.5 * (b - a).cross(c - a).length()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(bary: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
        bary.x * a + bary.y * b + bary.z * c
    }

    #[test]
    fn closest_point_matches_brute_force_sampling() {
        let (a, b, c) = (
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.2, 0.0),
            Vec3::new(0.3, 1.0, 0.4),
        );
        let mut seed = 7u32;
        let mut rnd = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 * 4.0 - 2.0
        };
        for _ in 0..200 {
            let p = Vec3::new(rnd(), rnd(), rnd());
            let q = point(closest_on_triangle(p, a, b, c), a, b, c);
            // Brute force over a fine barycentric grid: nothing on the triangle is closer.
            let n = 100;
            let mut best = f32::MAX;
            for i in 0..=n {
                for j in 0..=(n - i) {
                    let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
                    best = best.min(p.distance(point(Vec3::new(1.0 - u - v, u, v), a, b, c)));
                }
            }
            assert!(
                p.distance(q) <= best + 1e-5,
                "closest {} vs brute {}",
                p.distance(q),
                best
            );
            assert!(p.distance(q) >= best - 0.02, "brute force found nothing this close");
        }
    }

    #[test]
    fn normals_of_a_unit_square_point_up() {
        let pts = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        let n = vertex_normals(&pts, &[[0, 1, 2], [0, 2, 3]]);
        for v in n {
            assert!((v - Vec3::Z).length() < 1e-6);
        }
        assert!((triangle_area(pts[0], pts[1], pts[2]) - 0.5).abs() < 1e-7);
    }
}
