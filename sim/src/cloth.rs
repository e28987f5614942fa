//! The cloth as the solver sees it: rest positions, triangles, and the constraints derived from them.

use std::collections::HashMap;

use glam::Vec3;

use crate::geometry::triangle_area;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ClothError {
    #[error("cloth mesh has no triangles")]
    Empty,
    #[error("triangle {triangle} uses vertex {vertex}, but the mesh has {vertices} vertices")]
    IndexOutOfRange {
        triangle: usize,
        vertex: u32,
        vertices: usize,
    },
    #[error("rest position of vertex {vertex} is not finite: {value:?}")]
    NotFinite { vertex: usize, value: [f32; 3] },
    #[error("triangle {triangle} is degenerate (area {area:.3e} m²)")]
    Degenerate { triangle: usize, area: f32 },
    #[error("edge ({a}, {b}) is shared by {faces} triangles: the cloth must be a manifold surface")]
    NonManifoldEdge { a: u32, b: u32, faces: usize },
}

/// A triangle mesh in its rest shape. Metres.
#[derive(Clone, Debug)]
pub struct ClothMesh {
    /// [V] rest positions, metres.
    pub rest: Vec<Vec3>,
    /// [T] vertex indices, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

/// A bending hinge: `v = [x1, x2, x3, x4]`, x1 and x2 opposite the shared edge (x3, x4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hinge {
    pub v: [u32; 4],
    /// Rest dihedral angle, radians (0 = flat).
    pub rest: f32,
    /// Stiffness per unit bending rigidity, 1/m·m (dimensionless for a regular mesh): 3|e|²/(A₁+A₂).
    pub weight: f32,
}

/// The signed dihedral angle of hinge positions `x = [x1, x2, x3, x4]` (radians, 0 when flat) and
/// its gradient with respect to each of the four points (Bridson et al. 2003, "Simulation of clothing
/// with folds and wrinkles").
pub fn dihedral(x: [Vec3; 4]) -> (f32, [Vec3; 4]) {
    let [x1, x2, x3, x4] = x;
    let e = x4 - x3;
    let el = e.length().max(1e-12);
    let inv_el = 1.0 / el;
    let (a1, b1) = (x1 - x3, x1 - x4);
    let (a2, b2) = (x2 - x3, x2 - x4);
    let n1 = a1.cross(b1);
    let n2 = b2.cross(a2);
    let (i1, i2) = (
        1.0 / n1.length_squared().max(1e-24),
        1.0 / n2.length_squared().max(1e-24),
    );
    let (u1, u2) = (n1 * (el * i1), n2 * (el * i2));
    let u3 = n1 * (b1.dot(e) * inv_el * i1) + n2 * (b2.dot(e) * inv_el * i2);
    let u4 = -n1 * (a1.dot(e) * inv_el * i1) - n2 * (a2.dot(e) * inv_el * i2);
    // atan2(sin, cos) of the unit normals m1, m2: sin = (m2 × m1)·ê, cos = m1·m2. Both share the
    // positive factor 1/(|n1||n2|), which atan2 ignores, so no square roots are needed. Signed so that
    // the gradients above are its derivatives (checked by finite differences).
    let angle = atan2(n2.cross(n1).dot(e), el * n1.dot(n2));
    (angle, [u1, u2, u3, u4])
}

/// atan2(y, x) in (−π, π] to within 1e-6 rad: one division and a polynomial in (min/max)² (the
/// minimax odd polynomial of Abramowitz & Stegun 4.4.49's form, |error| ≤ 2e-8 on [0, 1] before
/// rounding). The solver calls it once per hinge projection; libm's atan2f cost 10 % of a dress frame.
#[inline]
pub fn atan2(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = (ax.min(ay), ax.max(ay));
    if hi == 0.0 {
        return 0.0;
    }
    let t = lo / hi;
    let t2 = t * t;
    let poly = [
        0.002_866_225_7f32,
        -0.016_165_737,
        0.042_909_614,
        -0.075_289_64,
        0.106_562_64,
        -0.142_089,
        0.199_935_51,
        -0.333_331_45,
    ]
    .iter()
    .fold(0.0f32, |acc, &c| acc * t2 + c);
    let mut a = t + t * t2 * poly;
    if ay > ax {
        a = std::f32::consts::FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = std::f32::consts::PI - a;
    }
    if y < 0.0 { -a } else { a }
}

/// A distance constraint between two vertices: rest length in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    pub a: u32,
    pub b: u32,
    pub rest: f32,
}

impl ClothMesh {
    pub fn new(rest: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Result<Self, ClothError> {
        let mesh = Self { rest, triangles };
        mesh.validate()?;
        Ok(mesh)
    }

    fn validate(&self) -> Result<(), ClothError> {
        if self.triangles.is_empty() {
            return Err(ClothError::Empty);
        }
        if let Some((vertex, p)) = self.rest.iter().enumerate().find(|(_, p)| !p.is_finite()) {
            return Err(ClothError::NotFinite {
                vertex,
                value: p.to_array(),
            });
        }
        for (t, tri) in self.triangles.iter().enumerate() {
            if let Some(&vertex) = tri.iter().find(|&&i| i as usize >= self.rest.len()) {
                return Err(ClothError::IndexOutOfRange {
                    triangle: t,
                    vertex,
                    vertices: self.rest.len(),
                });
            }
            let [a, b, c] = tri.map(|i| self.rest[i as usize]);
            let area = triangle_area(a, b, c);
            if area <= 1e-12 {
                return Err(ClothError::Degenerate { triangle: t, area });
            }
        }
        for ((a, b), faces) in self.edge_faces() {
            if faces.len() > 2 {
                return Err(ClothError::NonManifoldEdge {
                    a,
                    b,
                    faces: faces.len(),
                });
            }
        }
        Ok(())
    }

    /// Each undirected edge (low, high) with the triangles that use it.
    fn edge_faces(&self) -> HashMap<(u32, u32), Vec<usize>> {
        let mut map: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
        for (t, tri) in self.triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                map.entry((a.min(b), a.max(b))).or_default().push(t);
            }
        }
        map
    }

    /// Stretch links: every edge at its rest length. Sorted, so runs are deterministic.
    pub fn stretch_links(&self) -> Vec<Link> {
        let mut edges: Vec<_> = self.edge_faces().into_keys().collect();
        edges.sort_unstable();
        edges.into_iter().map(|(a, b)| self.link(a, b)).collect()
    }

    /// Bending hinges: every interior edge with its two opposite vertices, at the rest dihedral angle.
    /// Sorted by edge, so runs are deterministic.
    pub fn hinges(&self) -> Vec<Hinge> {
        let mut edges: Vec<_> = self
            .edge_faces()
            .into_iter()
            .filter(|(_, faces)| faces.len() == 2)
            .collect();
        edges.sort_unstable_by_key(|(e, _)| *e);
        edges
            .into_iter()
            .map(|((a, b), faces)| {
                let opposite = |t: usize| *self.triangles[t].iter().find(|&&i| i != a && i != b).expect("triangle");
                let v = [opposite(faces[0]), opposite(faces[1]), a, b];
                let x = v.map(|i| self.rest[i as usize]);
                let area = triangle_area(x[0], x[2], x[3]) + triangle_area(x[1], x[2], x[3]);
                // 3|e|²/(A₁+A₂) turns a per-length bending rigidity into this hinge's stiffness
                // (Grinspun et al. 2003), so the fabric's stiffness does not depend on the mesh size.
                let weight = 3.0 * x[2].distance_squared(x[3]) / area.max(1e-12);
                Hinge {
                    v,
                    rest: dihedral(x).0,
                    weight,
                }
            })
            .collect()
    }

    fn link(&self, a: u32, b: u32) -> Link {
        Link {
            a,
            b,
            rest: self.rest[a as usize].distance(self.rest[b as usize]),
        }
    }

    /// Lumped vertex masses, kg: a third of each adjacent triangle's rest area × areal density.
    pub fn vertex_masses(&self, density: f32) -> Vec<f32> {
        let mut m = vec![0.0f32; self.rest.len()];
        for tri in &self.triangles {
            let [a, b, c] = tri.map(|i| self.rest[i as usize]);
            let share = triangle_area(a, b, c) * density / 3.0;
            for &i in tri {
                m[i as usize] += share;
            }
        }
        m
    }

    /// A regular grid of `nx × nz` vertices spanning `size` metres in the XZ plane at height `y`.
    /// For tests and benchmarks.
    pub fn grid(nx: usize, nz: usize, size: f32, y: f32) -> Self {
        let rest = (0..nz)
            .flat_map(|j| (0..nx).map(move |i| (i, j)))
            .map(|(i, j)| Vec3::new(size * i as f32 / (nx - 1) as f32, y, size * j as f32 / (nz - 1) as f32))
            .collect();
        let mut triangles = Vec::new();
        for j in 0..nz - 1 {
            for i in 0..nx - 1 {
                let v = |a: usize, b: usize| (b * nx + a) as u32;
                // Alternate the diagonal so the grid has no preferred fold direction.
                if (i + j) % 2 == 0 {
                    triangles.push([v(i, j), v(i, j + 1), v(i + 1, j + 1)]);
                    triangles.push([v(i, j), v(i + 1, j + 1), v(i + 1, j)]);
                } else {
                    triangles.push([v(i, j), v(i, j + 1), v(i + 1, j)]);
                    triangles.push([v(i + 1, j), v(i, j + 1), v(i + 1, j + 1)]);
                }
            }
        }
        Self { rest, triangles }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_topology_counts_match_euler() {
        let g = ClothMesh::grid(5, 4, 1.0, 0.0);
        g.validate().unwrap();
        // A (5×4) grid: 4·4 + 5·3 axis edges + 12 diagonals = 43 edges, 24 triangles.
        assert_eq!(g.triangles.len(), 24);
        assert_eq!(g.stretch_links().len(), 43);
        // V − E + F = 1 for a disc.
        assert_eq!(g.rest.len() as i64 - 43 + 24, 1);
        // Bending: one hinge for every pair of triangles sharing an edge (brute force over all pairs),
        // its first two vertices opposite that edge.
        let hinges = g.hinges();
        let mut pairs = 0;
        for (s, a) in g.triangles.iter().enumerate() {
            for b in &g.triangles[s + 1..] {
                let shared: Vec<u32> = a.iter().copied().filter(|i| b.contains(i)).collect();
                if shared.len() == 2 {
                    pairs += 1;
                    let (lo, hi) = (shared[0].min(shared[1]), shared[0].max(shared[1]));
                    let h = hinges
                        .iter()
                        .find(|h| (h.v[2], h.v[3]) == (lo, hi))
                        .expect("hinge for shared edge");
                    assert!(a.contains(&h.v[0]) != b.contains(&h.v[0]) && a.contains(&h.v[1]) != b.contains(&h.v[1]));
                    assert!(h.rest.abs() < 1e-6, "a flat grid has flat hinges");
                }
            }
        }
        assert_eq!(pairs, 43 - 14, "interior edges = E − boundary edges (2·4 + 2·3)");
        assert_eq!(hinges.len(), pairs);
        let total: f32 = g.vertex_masses(0.2).iter().sum();
        assert!((total - 0.2).abs() < 1e-6, "mass {total} kg for 1 m² at 0.2 kg/m²");
    }

    #[test]
    fn dihedral_gradient_matches_finite_differences() {
        let x = [
            Vec3::new(0.1, 0.9, 0.2),
            Vec3::new(0.2, -0.8, 0.5),
            Vec3::new(-0.5, 0.0, 0.0),
            Vec3::new(0.6, 0.1, -0.1),
        ];
        let (angle, grad) = dihedral(x);
        // A folded hinge: 90° between the two faces gives ±π/2 for this layout up to the tilt.
        assert!(angle.abs() > 0.1 && angle.abs() < 3.0);
        let h = 1e-3f32;
        for i in 0..4 {
            for k in 0..3 {
                let (mut xp, mut xm) = (x, x);
                xp[i][k] += h;
                xm[i][k] -= h;
                let fd = (dihedral(xp).0 - dihedral(xm).0) / (2.0 * h);
                assert!(
                    (fd - grad[i][k]).abs() < 2e-3 * (1.0 + fd.abs()),
                    "d angle / d x{}[{k}]: fd {fd} vs {}",
                    i + 1,
                    grad[i][k]
                );
            }
        }
        // Rigid motions leave the angle unchanged: its gradient sums to zero.
        let sum: Vec3 = grad.iter().copied().sum();
        assert!(sum.length() < 1e-4);
    }

    #[test]
    fn fast_atan2_matches_the_library() {
        let mut worst = 0.0f64;
        for i in 0..2000 {
            let phi = -std::f64::consts::PI + std::f64::consts::TAU * i as f64 / 1999.0;
            for r in [1e-6f64, 0.3, 1.0, 250.0] {
                let (y, x) = ((r * phi.sin()) as f32, (r * phi.cos()) as f32);
                let want = (y as f64).atan2(x as f64);
                worst = worst.max((atan2(y, x) as f64 - want).abs());
            }
        }
        assert!(worst < 1e-6, "worst error {worst} rad");
        assert_eq!(atan2(0.0, 0.0), 0.0);
        assert_eq!(atan2(0.0, -1.0), std::f32::consts::PI);
        assert_eq!(atan2(1.0, 0.0), std::f32::consts::FRAC_PI_2);
    }

    #[test]
    fn dihedral_angle_matches_the_unit_normal_formula() {
        // Independent reference: the angle between the unit face normals, in f64, signed by the edge.
        let mut rng = 12345u64;
        let mut next = || {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((rng >> 33) as f64 / (1u64 << 31) as f64) * 2.0 - 1.0
        };
        for _ in 0..500 {
            let x: [Vec3; 4] = std::array::from_fn(|_| Vec3::new(next() as f32, next() as f32, next() as f32));
            let d = x.map(|p| glam::DVec3::new(p.x as f64, p.y as f64, p.z as f64));
            let e = d[3] - d[2];
            let m1 = (d[0] - d[2]).cross(d[0] - d[3]).normalize();
            let m2 = (d[1] - d[3]).cross(d[1] - d[2]).normalize();
            let want = m2.cross(m1).dot(e.normalize()).atan2(m1.dot(m2));
            let got = dihedral(x).0 as f64;
            // Near ±π the two may land on opposite branches of the same angle.
            let diff = (got - want + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            assert!(diff.abs() < 2e-4, "{x:?}: {got} vs {want}");
        }
    }

    #[test]
    fn bad_meshes_are_refused_clearly() {
        let p = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z, Vec3::ONE];
        assert_eq!(ClothMesh::new(p.clone(), vec![]).unwrap_err(), ClothError::Empty);
        assert!(matches!(
            ClothMesh::new(p.clone(), vec![[0, 1, 9]]),
            Err(ClothError::IndexOutOfRange { vertex: 9, .. })
        ));
        assert!(matches!(
            ClothMesh::new(p.clone(), vec![[0, 0, 1]]),
            Err(ClothError::Degenerate { .. })
        ));
        let fan = vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]];
        assert!(matches!(
            ClothMesh::new(p.clone(), fan),
            Err(ClothError::NonManifoldEdge { a: 0, b: 1, faces: 3 })
        ));
        let mut nan = p;
        nan[2].y = f32::NAN;
        assert!(matches!(
            ClothMesh::new(nan, vec![[0, 1, 2]]),
            Err(ClothError::NotFinite { vertex: 2, .. })
        ));
    }
}
