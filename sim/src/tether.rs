//! Long-range attachments (Kim, Chentanez and Müller 2012): each free vertex of a cloth that hangs from
//! pinned vertices may be at most its geodesic rest distance (times a small allowance) from the nearest
//! pinned vertex.
//!
//! Why: Gauss–Seidel stretch passes correct an error one edge per pass, so the stretch that gravity
//! accumulates along a long hanging piece (a dress from its waistband) is only removed at the cost of
//! many substeps. A tether is one unilateral constraint per vertex straight to its anchor: it removes
//! the low-frequency sag at once and leaves the local edges to the stretch passes. It never pulls a
//! vertex closer than the allowance (no compression, no shortcut through the body), and its anchor is
//! pinned, so the projection moves the free vertex alone and the tethers are independent of each other.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use glam::Vec3;

use crate::cloth::Link;

/// One free vertex held within `length` metres of a pinned `anchor`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tether {
    pub vertex: u32,
    pub anchor: u32,
    /// Metres: the geodesic rest distance times (1 + allowance).
    pub length: f32,
}

/// A tether for every one of `vertices` connected to one of `anchors` over `edges` (at their rest
/// lengths): its anchor is the one nearest
/// along the mesh at rest (Dijkstra over the rest edge lengths, from all anchors at once), its length
/// that path's length × (1 + `allowance`). The path runs along edges, so it is at least the true
/// geodesic distance: a tether is never tighter than the surface allows. Anchors get no tether.
pub fn tethers(vertices: usize, edges: &[Link], anchors: &[u32], allowance: f32) -> Vec<Tether> {
    let n = vertices;
    let mut adjacent = vec![Vec::new(); n];
    for l in edges {
        adjacent[l.a as usize].push((l.b, l.rest));
        adjacent[l.b as usize].push((l.a, l.rest));
    }
    // (distance, anchor) per vertex; ties go to the lower anchor index, so the result is deterministic.
    let mut best = vec![(f32::INFINITY, u32::MAX); n];
    let mut heap = BinaryHeap::new();
    for &a in anchors {
        best[a as usize] = (0.0, a);
        heap.push(Reverse((Dist(0.0), a, a)));
    }
    while let Some(Reverse((Dist(d), v, anchor))) = heap.pop() {
        if (d, anchor) != best[v as usize] {
            continue;
        }
        for &(u, len) in &adjacent[v as usize] {
            let next = (d + len, anchor);
            let old = best[u as usize];
            if next.0 < old.0 || (next.0 == old.0 && anchor < old.1) {
                best[u as usize] = next;
                heap.push(Reverse((Dist(next.0), u, anchor)));
            }
        }
    }
    let is_anchor = {
        let mut f = vec![false; n];
        anchors.iter().for_each(|&a| f[a as usize] = true);
        f
    };
    best.iter()
        .enumerate()
        .filter(|&(v, &(d, _))| d.is_finite() && !is_anchor[v])
        .map(|(v, &(d, anchor))| Tether {
            vertex: v as u32,
            anchor,
            length: d * (1.0 + allowance),
        })
        .collect()
}

/// Pull every tethered vertex of `p` (metres) that is farther than its tether's length from its
/// anchor back towards that sphere, by at most `max_step` metres. Anchors are pinned, so the vertex
/// takes the whole correction. Only vertices that hang from their anchor (below it along `up`, a unit
/// vector against gravity) are pulled; those `resting` (in contact with the body) are not.
///
/// The cap is what keeps a tether from pulling cloth through the body: the straight line to the anchor
/// may cross a limb (the seat of shorts in a tuck), and contact, which comes after, only sees surfaces
/// within its query radius. A tether that moves a vertex at most about the collision thickness per
/// substep leaves contact able to push it back out the side it came from.
pub fn project(p: &mut [Vec3], tethers: &[Tether], resting: impl Fn(usize) -> bool, up: Vec3, max_step: f32) {
    for t in tethers {
        if resting(t.vertex as usize) {
            continue;
        }
        let a = p[t.anchor as usize];
        let d = p[t.vertex as usize] - a;
        if d.dot(up) >= 0.0 {
            // Not hanging from its anchor: the tether would carry no weight, only fight what lifts
            // the cloth (a limb, a ball pushing it up), and its straight line runs through that.
            continue;
        }
        let len2 = d.length_squared();
        if len2 > t.length * t.length {
            let len = len2.sqrt();
            let over = (len - t.length).min(max_step);
            p[t.vertex as usize] -= d * (over / len);
        }
    }
}

/// A non-negative f32 ordered for the heap (distances are never NaN).
#[derive(Clone, Copy, PartialEq)]
struct Dist(f32);
impl Eq for Dist {}
impl PartialOrd for Dist {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Dist {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloth::ClothMesh;

    #[test]
    fn tether_lengths_are_the_shortest_edge_paths() {
        // A 6 × 5 grid pinned along its first row (z = 0): every vertex's nearest anchor is straight
        // "above" it along an axis edge line, at distance z.
        let g = ClothMesh::grid(6, 5, 1.0, 0.0);
        let anchors: Vec<u32> = (0..6).collect();
        let t = tethers(g.rest.len(), &g.stretch_links(), &anchors, 0.0);
        assert_eq!(t.len(), 6 * 4);
        for t in &t {
            let (v, a) = (g.rest[t.vertex as usize], g.rest[t.anchor as usize]);
            assert!(
                (t.length - v.z).abs() < 1e-6,
                "vertex {}: {} vs z {}",
                t.vertex,
                t.length,
                v.z
            );
            assert!(
                (a.x - v.x).abs() < 1e-6 && a.z == 0.0,
                "anchor of {} is not above it",
                t.vertex
            );
        }
        // Brute force: the edge-path distance is at least the Euclidean one to every anchor.
        let t = tethers(g.rest.len(), &g.stretch_links(), &[0], 0.1);
        for t in &t {
            let euclid = g.rest[t.vertex as usize].distance(g.rest[0]);
            assert!(t.length >= euclid * 1.1 - 1e-6);
        }
    }

    #[test]
    fn projection_only_shortens_and_lands_on_the_sphere() {
        let start = vec![Vec3::ZERO, Vec3::new(0.0, -2.0, 0.0), Vec3::new(0.5, -0.1, 0.0)];
        let t = [
            Tether {
                vertex: 1,
                anchor: 0,
                length: 1.5,
            },
            Tether {
                vertex: 2,
                anchor: 0,
                length: 1.0,
            },
        ];
        let mut p = start.clone();
        project(&mut p, &t, |_| false, Vec3::Y, 1.0);
        assert!((p[1] - Vec3::new(0.0, -1.5, 0.0)).length() < 1e-6, "{:?}", p[1]);
        assert_eq!(p[2], start[2], "a slack tether must not move its vertex");
        // Capped: 0.2 m of the 0.5 m excess, along the line to the anchor.
        let mut p = start.clone();
        project(&mut p, &t, |_| false, Vec3::Y, 0.2);
        assert!((p[1] - Vec3::new(0.0, -1.8, 0.0)).length() < 1e-6, "{:?}", p[1]);
        // Resting (in contact): untouched.
        let mut p = start.clone();
        project(&mut p, &t, |v| v == 1, Vec3::Y, 1.0);
        assert_eq!(p, start);
        // Above its anchor (lifted, not hanging): untouched however far.
        let lifted = vec![Vec3::ZERO, Vec3::new(0.0, 2.0, 0.0), Vec3::new(0.5, -0.1, 0.0)];
        let mut p = lifted.clone();
        project(&mut p, &t, |_| false, Vec3::Y, 1.0);
        assert_eq!(p, lifted);
    }

    #[test]
    fn unconnected_vertices_get_no_tether() {
        // Two separate triangles, anchored on the first only.
        let link = |a, b| Link { a, b, rest: 1.0 };
        let edges = [link(0, 1), link(1, 2), link(2, 0), link(3, 4), link(4, 5), link(5, 3)];
        let t = tethers(6, &edges, &[0], 0.0);
        let mut v: Vec<u32> = t.iter().map(|t| t.vertex).collect();
        v.sort_unstable();
        assert_eq!(v, vec![1, 2]);
    }
}
