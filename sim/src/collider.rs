//! The moving body as a collider: a triangle mesh whose vertices move linearly between two frames,
//! with a uniform spatial hash of the triangles' swept boxes for closest-point queries.

use glam::Vec3;

use crate::geometry::{closest_on_triangle, vertex_normals};

/// The collider's fixed topology and the hash's cell size.
#[derive(Clone, Debug)]
pub struct Collider {
    /// [T] triangles, counter-clockwise seen from outside (normals point out of the body).
    pub triangles: Vec<[u32; 3]>,
    pub vertices: usize,
}

/// One pose of the collider: positions and their vertex normals.
#[derive(Clone, Debug)]
pub struct ColliderFrame {
    /// [V] metres.
    pub points: Vec<Vec3>,
    /// [V] unit outward vertex normals.
    pub normals: Vec<Vec3>,
}

impl Collider {
    pub fn new(triangles: Vec<[u32; 3]>, vertices: usize) -> Self {
        Self { triangles, vertices }
    }

    /// A frame of this collider at `points` (normals computed here); `points` must have one entry per
    /// collider vertex.
    pub fn frame(&self, points: Vec<Vec3>) -> Result<ColliderFrame, FrameSizeError> {
        if points.len() != self.vertices {
            return Err(FrameSizeError {
                got: points.len(),
                want: self.vertices,
            });
        }
        let normals = vertex_normals(&points, &self.triangles);
        Ok(ColliderFrame { points, normals })
    }

    /// Hash the triangles swept from `from` to `to`, for queries within `radius` of the surface.
    pub fn sweep<'a>(&'a self, from: &'a ColliderFrame, to: &'a ColliderFrame, radius: f32) -> Sweep<'a> {
        Sweep::build(self, from, to, radius, None)
    }

    /// As [`Collider::sweep`], hashing only the triangles whose swept, inflated boxes reach the box
    /// `[lo, hi]` (metres): queries must stay inside it. A garment covers part of the body; hashing the
    /// rest would be wasted work every step.
    pub fn sweep_within<'a>(
        &'a self,
        from: &'a ColliderFrame,
        to: &'a ColliderFrame,
        radius: f32,
        lo: Vec3,
        hi: Vec3,
    ) -> Sweep<'a> {
        Sweep::build(self, from, to, radius, Some((lo, hi)))
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
#[error("collider frame has {got} points, its topology {want}")]
pub struct FrameSizeError {
    pub got: usize,
    pub want: usize,
}

/// The closest surface point found for a query.
#[derive(Clone, Copy, Debug)]
pub struct Contact {
    pub triangle: u32,
    /// Barycentric weights of the closest point in `triangle`.
    pub bary: Vec3,
    /// The closest point at the query time, metres.
    pub point: Vec3,
    /// Outward normal there (interpolated vertex normals).
    pub normal: Vec3,
    /// Signed distance of the query point along `normal`, metres: negative inside the body.
    pub distance: f32,
}

/// Triangles bucketed by the grid cells their swept, inflated boxes touch.
pub struct Sweep<'a> {
    collider: &'a Collider,
    from: &'a ColliderFrame,
    to: &'a ColliderFrame,
    cell: f32,
    radius: f32,
    /// Hash table of `buckets` slots: `start[s]..start[s + 1]` indexes `items`.
    start: Vec<u32>,
    items: Vec<u32>,
    /// Per triangle: bounding-sphere centre at the sweep's start and end, and a radius covering both
    /// (and every moment between); a cheap reject before the exact closest-point test.
    bounds: Vec<(Vec3, Vec3, f32)>,
}

fn cell_of(p: Vec3, cell: f32) -> [i32; 3] {
    (p / cell).floor().as_ivec3().to_array()
}

fn slot(c: [i32; 3], buckets: usize) -> usize {
    // Teschner et al. 2003 spatial hash primes.
    let h = (c[0] as i64).wrapping_mul(73_856_093)
        ^ (c[1] as i64).wrapping_mul(19_349_663)
        ^ (c[2] as i64).wrapping_mul(83_492_791);
    h.rem_euclid(buckets as i64) as usize
}

impl<'a> Sweep<'a> {
    fn build(
        collider: &'a Collider,
        from: &'a ColliderFrame,
        to: &'a ColliderFrame,
        radius: f32,
        region: Option<(Vec3, Vec3)>,
    ) -> Self {
        // Cells about the size of a body triangle's swept box keep buckets short.
        let mut edge_sum = 0.0f32;
        for t in &collider.triangles {
            edge_sum += from.points[t[0] as usize].distance(from.points[t[1] as usize]);
        }
        let mean_edge = edge_sum / collider.triangles.len().max(1) as f32;
        let cell = (2.0 * mean_edge).max(radius).max(1e-3);
        let buckets = (collider.triangles.len() * 4).next_power_of_two().max(64);
        let boxes: Vec<(Vec3, Vec3)> = collider
            .triangles
            .iter()
            .map(|t| {
                let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
                for &i in t {
                    for p in [from.points[i as usize], to.points[i as usize]] {
                        lo = lo.min(p);
                        hi = hi.max(p);
                    }
                }
                (lo - Vec3::splat(radius), hi + Vec3::splat(radius))
            })
            .collect();
        // Counting sort into the table: count, prefix sum, fill.
        let mut count = vec![0u32; buckets + 1];
        let for_cells = |lo: Vec3, hi: Vec3, f: &mut dyn FnMut(usize)| {
            let (a, b) = (cell_of(lo, cell), cell_of(hi, cell));
            for x in a[0]..=b[0] {
                for y in a[1]..=b[1] {
                    for z in a[2]..=b[2] {
                        f(slot([x, y, z], buckets));
                    }
                }
            }
        };
        // Triangles outside the region go into no cell: no query inside the region can need them.
        let wanted = |lo: Vec3, hi: Vec3| region.is_none_or(|(a, b)| lo.cmple(b).all() && hi.cmpge(a).all());
        for &(lo, hi) in &boxes {
            if wanted(lo, hi) {
                for_cells(lo, hi, &mut |s| count[s + 1] += 1);
            }
        }
        for s in 0..buckets {
            count[s + 1] += count[s];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; count[buckets] as usize];
        for (t, &(lo, hi)) in boxes.iter().enumerate() {
            if !wanted(lo, hi) {
                continue;
            }
            for_cells(lo, hi, &mut |s| {
                items[fill[s] as usize] = t as u32;
                fill[s] += 1;
            });
        }
        let bounds = collider
            .triangles
            .iter()
            .map(|t| {
                let [a0, b0, c0] = t.map(|i| from.points[i as usize]);
                let [a1, b1, c1] = t.map(|i| to.points[i as usize]);
                let (m0, m1) = ((a0 + b0 + c0) / 3.0, (a1 + b1 + c1) / 3.0);
                // Linear motion of each vertex: its offset from the moving centroid is linear too,
                // so the larger of the two end radii bounds it at every time in between.
                let r0 = m0.distance(a0).max(m0.distance(b0)).max(m0.distance(c0));
                let r1 = m1.distance(a1).max(m1.distance(b1)).max(m1.distance(c1));
                (m0, m1, r0.max(r1))
            })
            .collect();
        Self {
            collider,
            from,
            to,
            cell,
            radius,
            start: count,
            items,
            bounds,
        }
    }

    fn bucket(&self, p: Vec3) -> &[u32] {
        let s = slot(cell_of(p, self.cell), self.start.len() - 1);
        &self.items[self.start[s] as usize..self.start[s + 1] as usize]
    }

    /// Triangles that may lie within `radius` of `p` at any time of the sweep.
    pub fn candidates(&self, p: Vec3) -> &[u32] {
        self.bucket(p)
    }

    /// The collider's vertex `i` at sweep time `s` in [0, 1].
    pub fn point_at(&self, i: u32, s: f32) -> Vec3 {
        self.from.points[i as usize].lerp(self.to.points[i as usize], s)
    }

    /// The closest surface point to `p` within the query radius, at sweep time `s` in [0, 1].
    pub fn closest(&self, p: Vec3, s: f32) -> Option<Contact> {
        self.closest_from(p, s, None)
    }

    /// [`Sweep::closest`], trying triangle `hint` first (a cloth vertex's last contact: usually still
    /// the closest, so the reject radius shrinks to its distance before the bucket is searched). The
    /// answer is the same point; between triangles at exactly the same distance (a shared edge or
    /// vertex, where the point and its normal agree) the hint wins.
    pub fn closest_from(&self, p: Vec3, s: f32, hint: Option<u32>) -> Option<Contact> {
        let mut best: Option<(f32, u32, Vec3, Vec3)> = None;
        let mut reach = self.radius;
        let hint = hint.filter(|&t| (t as usize) < self.bounds.len());
        let try_triangle = |t: u32, best: &mut Option<(f32, u32, Vec3, Vec3)>, reach: &mut f32| {
            let tri = self.collider.triangles[t as usize];
            let [a, b, c] = tri.map(|i| self.point_at(i, s));
            let bary = closest_on_triangle(p, a, b, c);
            let q = bary.x * a + bary.y * b + bary.z * c;
            let d2 = p.distance_squared(q);
            if d2 <= *reach * *reach && best.is_none_or(|(bd, ..)| d2 < bd) {
                *best = Some((d2, t, bary, q));
                // Only a closer triangle can win now: shrink the reject radius.
                *reach = d2.sqrt();
            }
        };
        if let Some(t) = hint {
            try_triangle(t, &mut best, &mut reach);
        }
        for &t in self.bucket(p) {
            if Some(t) == hint {
                continue;
            }
            let (m0, m1, r) = self.bounds[t as usize];
            if p.distance_squared(m0.lerp(m1, s)) > (reach + r) * (reach + r) {
                continue;
            }
            try_triangle(t, &mut best, &mut reach);
        }
        let (_, triangle, bary, point) = best?;
        let tri = self.collider.triangles[triangle as usize];
        let n = |f: &ColliderFrame| {
            bary.x * f.normals[tri[0] as usize]
                + bary.y * f.normals[tri[1] as usize]
                + bary.z * f.normals[tri[2] as usize]
        };
        let normal = n(self.from).lerp(n(self.to), s).normalize_or_zero();
        Some(Contact {
            triangle,
            bary,
            point,
            normal,
            distance: (p - point).dot(normal),
        })
    }

    /// Where the surface point of `contact` was at sweep time `s`.
    pub fn surface_point(&self, contact: &Contact, s: f32) -> Vec3 {
        let tri = self.collider.triangles[contact.triangle as usize];
        let [a, b, c] = tri.map(|i| self.point_at(i, s));
        contact.bary.x * a + contact.bary.y * b + contact.bary.z * c
    }

    /// The largest distance any collider vertex moves over the sweep.
    pub fn max_motion(&self) -> f32 {
        self.from
            .points
            .iter()
            .zip(&self.to.points)
            .map(|(a, b)| a.distance_squared(*b))
            .fold(0.0f32, f32::max)
            .sqrt()
    }

    /// The largest distance any collider vertex of the triangles near `points` moves over the sweep.
    pub fn max_motion_near(&self, points: &[Vec3]) -> f32 {
        let mut seen = vec![false; self.collider.triangles.len()];
        let mut worst = 0.0f32;
        for &p in points {
            for &t in self.bucket(p) {
                if std::mem::replace(&mut seen[t as usize], true) {
                    continue;
                }
                for &i in &self.collider.triangles[t as usize] {
                    worst = worst.max(self.from.points[i as usize].distance(self.to.points[i as usize]));
                }
            }
        }
        worst
    }
}

/// A closed triangle mesh of a sphere (subdivided icosahedron), outward normals. For tests.
pub fn icosphere(center: Vec3, radius: f32, subdivisions: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let t = (1.0 + 5.0f32.sqrt()) / 2.0;
    let mut p: Vec<Vec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        let mut mid = std::collections::HashMap::new();
        let mut midpoint = |a: u32, b: u32, p: &mut Vec<Vec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                p.push(((p[a as usize] + p[b as usize]) * 0.5).normalize());
                (p.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(f.len() * 4);
        for [a, b, c] in f {
            let (ab, bc, ca) = (midpoint(a, b, &mut p), midpoint(b, c, &mut p), midpoint(c, a, &mut p));
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = next;
    }
    (p.into_iter().map(|v| center + v * radius).collect(), f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_distances_match_the_analytic_sphere() {
        let (pts, tris) = icosphere(Vec3::new(0.1, 0.2, 0.3), 0.5, 4);
        let collider = Collider::new(tris, pts.len());
        let frame = collider.frame(pts).unwrap();
        let sweep = collider.sweep(&frame, &frame, 0.1);
        // Points just outside and inside: the mesh is within the chord sagitta (~0.6 mm) of the sphere.
        for (k, r) in [(0, 0.53f32), (1, 0.47), (2, 0.505), (3, 0.45)] {
            let dir = Vec3::new(1.0, 0.3 * k as f32, -0.7).normalize();
            let p = Vec3::new(0.1, 0.2, 0.3) + dir * r;
            let c = sweep.closest(p, 0.0).expect("within radius");
            assert!((c.distance - (r - 0.5)).abs() < 2e-3, "r {r}: distance {}", c.distance);
            assert!(c.normal.dot(dir) > 0.99, "normal {:?} not outward", c.normal);
        }
        assert!(
            sweep.closest(Vec3::new(0.1, 0.2 + 0.75, 0.3), 0.0).is_none(),
            "found a surface beyond the radius"
        );
    }

    #[test]
    fn a_hint_never_changes_the_closest_point() {
        let (pts, tris) = icosphere(Vec3::ZERO, 0.3, 3);
        let collider = Collider::new(tris, pts.len());
        let a = collider.frame(pts.clone()).unwrap();
        let b = collider.frame(pts.iter().map(|p| *p * 1.05).collect()).unwrap();
        let sweep = collider.sweep(&a, &b, 0.03);
        let mut rng = 7u64;
        let mut next = || {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (rng >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut found = 0;
        for k in 0..400 {
            let dir = Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5).normalize();
            let p = dir * (0.29 + 0.06 * next());
            let s = next();
            let plain = sweep.closest(p, s);
            // Hints: the answer itself, a triangle far away, a neighbour's answer, an invalid index.
            let hints = [plain.map(|c| c.triangle), Some(k % 1280), Some(u32::MAX)];
            for hint in hints {
                let hinted = sweep.closest_from(p, s, hint);
                match (plain, hinted) {
                    (None, None) => {}
                    (Some(x), Some(y)) => {
                        assert!((x.point - y.point).length() < 1e-6, "{p:?} hint {hint:?}");
                        assert!((x.distance - y.distance).abs() < 1e-6);
                        assert!(x.normal.dot(y.normal) > 0.9999);
                        found += 1;
                    }
                    _ => panic!("{p:?} hint {hint:?}: {plain:?} vs {hinted:?}"),
                }
            }
        }
        assert!(found > 300, "too few points near the surface: {found}");
    }

    #[test]
    fn sweep_interpolates_between_frames() {
        let (pts, tris) = icosphere(Vec3::ZERO, 0.2, 2);
        let collider = Collider::new(tris, pts.len());
        let a = collider.frame(pts.clone()).unwrap();
        let b = collider
            .frame(pts.iter().map(|p| *p + Vec3::new(0.3, 0.0, 0.0)).collect())
            .unwrap();
        let sweep = collider.sweep(&a, &b, 0.05);
        let p = Vec3::new(0.15 + 0.21, 0.0, 0.0);
        // Halfway, the sphere's centre is at x = 0.15: p lies 1 cm outside.
        let c = sweep.closest(p, 0.5).unwrap();
        assert!((c.distance - 0.01).abs() < 2e-3, "{}", c.distance);
        assert!((sweep.max_motion_near(&[p]) - 0.3).abs() < 1e-5);
    }
}
