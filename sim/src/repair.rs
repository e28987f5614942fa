//! End-of-step penetration repair: cloth found inside the collider deeper than the substeps' collision
//! queries look is pushed back out, if it can go without tearing from its neighbours.
//!
//! Why: the substeps' queries reach 2 × (thickness + body motion) ≈ 16 mm, the radius that keeps their
//! hash cheap, and a vertex that finds no surface within it is taken to be outside. One that got deeper
//! (a limb closing on the cloth in a pinch, cloth drawn in by its own stretch) stays in until the body
//! leaves it. One deep query per step, the one that also measures the share inside, finds those and
//! hands them back to the collision pass.

use std::collections::HashMap;

use glam::Vec3;

use crate::metrics::Surface;

/// How much longer (metres) a push may make a vertex's longest edge.
pub const EDGE_GROWTH: f32 = 0.01;

/// One planned push: vertex, where it goes (metres), the outward normal there.
pub type Push = (usize, Vec3, Vec3);

/// The pushes that bring the vertices of `points` found inside `surface` to `thickness` metres outside
/// it, and how many inside vertices were left where they are (`neighbours[i]`: the vertices sharing an
/// edge with i).
///
/// A push is kept only if it keeps the vertex with its neighbours, where they are or where their own
/// push takes them (a patch that went in together comes out together): where limbs overlap, the closest
/// surface can be the far side of the other limb, and a vertex sent there would tear a spike out of the
/// cloth. Its longest edge may grow by at most [`EDGE_GROWTH`].
pub fn plan(
    points: &[Vec3],
    neighbours: &[Vec<u32>],
    surface: &Surface<'_>,
    thickness: f32,
    pool: Option<&rayon::ThreadPool>,
) -> (Vec<Push>, usize) {
    let scan = |(i, p): (usize, &Vec3)| {
        surface
            .signed(*p)
            .filter(|c| c.distance < 0.0)
            .map(|c| (i, c.point + c.normal * thickness, c.normal))
    };
    let found: Vec<Push> = match pool {
        Some(pool) => {
            use rayon::prelude::*;
            pool.install(|| {
                points
                    .par_iter()
                    .enumerate()
                    .with_min_len(256)
                    .filter_map(scan)
                    .collect()
            })
        }
        None => points.iter().enumerate().filter_map(scan).collect(),
    };
    let target: HashMap<usize, Vec3> = found.iter().map(|&(i, to, _)| (i, to)).collect();
    let at = |j: u32| points[j as usize];
    let moved = |j: u32| target.get(&(j as usize)).copied().unwrap_or(points[j as usize]);
    let longest = |i: usize, p: Vec3, at: &dyn Fn(u32) -> Vec3| {
        neighbours[i].iter().map(|&j| p.distance(at(j))).fold(0.0f32, f32::max)
    };
    let (kept, left): (Vec<Push>, Vec<Push>) = found
        .into_iter()
        .partition(|&(i, to, _)| longest(i, to, &moved) <= longest(i, points[i], &at) + EDGE_GROWTH);
    (kept, left.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collider::{Collider, icosphere};
    use crate::metrics::near_triangles;

    #[test]
    fn deep_points_come_out_together_and_a_tearing_push_is_refused() {
        // A 10 cm ball; a strip of five points along x, 1 cm apart, near its top.
        let (v, t) = icosphere(Vec3::ZERO, 0.1, 4);
        let collider = Collider::new(t, v.len());
        let frame = collider.frame(v).unwrap();
        let strip =
            |ys: [f32; 5]| -> Vec<Vec3> { (0..5).map(|k| Vec3::new(0.01 * (k as f32 - 2.0), ys[k], 0.0)).collect() };
        let neighbours: Vec<Vec<u32>> = (0..5u32)
            .map(|k| [k.wrapping_sub(1), k + 1].into_iter().filter(|&j| j < 5).collect())
            .collect();
        let thickness = 0.004;
        let check = |points: &[Vec3]| {
            let near = near_triangles(points, &collider, &frame, 0.05);
            let surface = Surface::new(&frame, &near, 0.05);
            plan(points, &neighbours, &surface, thickness, None)
        };
        // The middle point 3 cm deep, its neighbours outside: it comes out on top, 4 mm above the
        // sphere (within the mesh's ~0.3 mm chord error).
        let (pushes, left) = check(&strip([0.104, 0.104, 0.07, 0.104, 0.104]));
        assert_eq!(left, 0);
        assert_eq!(pushes.len(), 1);
        let (i, to, n) = pushes[0];
        assert_eq!(i, 2);
        assert!((to.length() - 0.104).abs() < 1e-3 && to.y > 0.1, "{to:?}");
        assert!(n.dot(Vec3::Y) > 0.99);
        // The whole strip 2-3 cm deep: every point comes out, none held back by its neighbours.
        let (pushes, left) = check(&strip([0.075, 0.08, 0.072, 0.08, 0.075]));
        assert_eq!((pushes.len(), left), (5, 0));
        // The middle point deep inside while its neighbours hang 6 cm below the ball's bottom: sent to
        // the top it would leave them 10 cm behind, so it stays (and is counted).
        let (pushes, left) = check(&strip([-0.16, -0.16, 0.07, -0.16, -0.16]));
        assert_eq!((pushes.len(), left), (0, 1));
        // Nothing inside, nothing to do.
        let (pushes, left) = check(&strip([0.11; 5]));
        assert_eq!((pushes.len(), left), (0, 0));
    }
}
