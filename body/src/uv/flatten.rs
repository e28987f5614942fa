//! Flattening one chart (a topological disk) onto a square, fold-free by construction.
//!
//! 1. Tutte's barycentric embedding: the boundary loop goes onto the square (four given corner vertices
//!    on the square's corners, the vertices between them spaced by 3D arc length), every interior vertex
//!    at the mean of its neighbours. Tutte's theorem: with a convex boundary and positive weights the
//!    embedding is a bijection onto the square, no face flipped.
//! 2. SLIM (Rabinovich et al., "Scalable Locally Injective Mappings", 2017) on the symmetric Dirichlet
//!    energy Σ A_f (σ₁² + σ₂² + σ₁⁻² + σ₂⁻²), with the rest surface scaled to the square's area: each
//!    step solves a reweighted least-squares problem (matrix-free conjugate gradients), then moves
//!    towards its solution no further than the first face flip (the roots of each face's signed area
//!    along the step) and only while the energy falls. The energy is infinite for a flipped face, so
//!    every iterate stays fold-free. Boundary vertices slide along their side of the square (corners
//!    fixed), so the boundary stays the square's and the map stays a bijection onto it: no overlaps.
//!    (The boundary is joined to the square by a thin strip of virtual faces, see
//!    [`flatten_to_square`], so no real face is pressed flat against a side.)
//!
//! Coordinates here are the square's (x right, y up, the units of the caller's square); faces are
//! counter-clockwise in them when they are counter-clockwise seen from outside the surface.

use glam::{DVec2, Vec2, Vec3};

/// A flattening that could not be set up.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FlattenError {
    #[error("corner {0} of the square is not on the chart's boundary loop")]
    CornerNotOnBoundary(usize),
    #[error("the corners are not in counter-clockwise order along the boundary loop")]
    CornerOrder,
    #[error("the Tutte embedding left face {0} flipped or degenerate (is the chart a disk?)")]
    TutteFold(usize),
}

/// How the optimisation went (for the notes and the atlas metrics).
#[derive(Clone, Copy, Debug, Default)]
pub struct FlattenStats {
    /// Symmetric Dirichlet energy per unit area (4 = isometric) after Tutte and at the end.
    pub energy_tutte: f64,
    pub energy: f64,
    pub iterations: usize,
}

/// Options of [`flatten_to_square`].
#[derive(Clone, Copy, Debug)]
pub struct FlattenOptions {
    /// Square `[lo, hi]²`.
    pub lo: f32,
    pub hi: f32,
    /// Rest width of the virtual strip between the chart's boundary and the square.
    pub strip: f32,
    /// SLIM steps at most.
    pub max_iterations: usize,
    /// Stop when a step lowers the energy by less than this fraction.
    pub tolerance: f64,
}

/// The SLIM steps' linear solves: loose (each step only needs a descent direction; measured on the
/// default body, tighter solves change the layout's metrics in the third digit at 3× the time).
const CG_TOL: f64 = 1e-6;
const CG_ITER: usize = 50;

struct Face {
    v: [usize; 3],
    /// Rest area (scaled so the chart's area is the square's).
    area: f64,
    /// Gradients of the three barycentric basis functions in the face's rest frame: J = Σ_k u_k g_kᵀ.
    g: [DVec2; 3],
}

impl Face {
    /// Face `v` with rest corners `q` (2D, counter-clockwise).
    fn new(v: [usize; 3], q: [DVec2; 3]) -> Face {
        let (q1, q2) = (q[1] - q[0], q[2] - q[0]);
        let det = q1.perp_dot(q2);
        // Rows of Q⁻¹ for Q = [q1 q2]: g1, g2; g0 = −g1 − g2.
        let (g1, g2) = if det.abs() > 1e-300 {
            (DVec2::new(q2.y, -q2.x) / det, DVec2::new(-q1.y, q1.x) / det)
        } else {
            (DVec2::ZERO, DVec2::ZERO)
        };
        Face {
            v,
            area: det.abs() * 0.5,
            g: [-g1 - g2, g1, g2],
        }
    }
}

/// Flatten the chart with vertices `rest` [V] (3D, metres), faces `faces` [F] (CCW from outside) and
/// boundary loop `boundary` (CCW from outside, vertex ids) onto the square; `corners` are the boundary
/// vertices that go to the square's bottom-left, bottom-right, top-right and top-left corners, in loop
/// order. Returns [V] positions in the square's coordinates.
///
/// The chart's own boundary does not lie on the square: a strip of virtual faces, one quad per
/// boundary edge and `opt.strip` wide at rest, joins it to an outer ring of virtual vertices that lies
/// on the square. So no real face is ever forced flat against a side (faces with all corners on the
/// boundary: ears, and one-face-wide necks where the seam meets a rim), while the whole (chart + strip)
/// is still a disk with a convex boundary, so Tutte's theorem and the flip-free steps keep it a
/// bijection onto the square: the chart cannot overlap itself.
pub fn flatten_to_square(
    rest: &[Vec3],
    faces: &[[u32; 3]],
    boundary: &[u32],
    corners: [u32; 4],
    opt: &FlattenOptions,
) -> Result<(Vec<Vec2>, FlattenStats), FlattenError> {
    let nv = rest.len();
    let nb = boundary.len();
    // Vertices 0..nv are the chart's, nv + i the outer ring vertex of boundary[i].
    let n_all = nv + nb;
    let (lo, hi) = (f64::from(opt.lo), f64::from(opt.hi));
    let strip = f64::from(opt.strip);
    let mut at = [0usize; 4];
    for (k, c) in corners.iter().enumerate() {
        at[k] = boundary
            .iter()
            .position(|v| v == c)
            .ok_or(FlattenError::CornerNotOnBoundary(k))?;
    }
    let steps = |a: usize, b: usize| (b + nb - a) % nb;
    if !(1..4).all(|k| steps(at[0], at[k - 1]) < steps(at[0], at[k])) {
        return Err(FlattenError::CornerOrder);
    }
    // The rest surface scaled to the square inside the strip (square units per metre).
    let total: f64 = faces
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| rest[v as usize].as_dvec3());
            (b - a).cross(c - a).length() * 0.5
        })
        .sum();
    let inner = (hi - lo - 2.0 * strip).max(1e-9);
    let scale = (inner * inner / total.max(1e-30)).sqrt();
    // 1. The outer ring on the square: corners on its corners, the rest spaced by the 3D arc length of
    //    their boundary vertices; they slide along their side, corners stay.
    let square = [
        DVec2::new(lo, lo),
        DVec2::new(hi, lo),
        DVec2::new(hi, hi),
        DVec2::new(lo, hi),
    ];
    let mut u = vec![DVec2::ZERO; n_all];
    let mut free = vec![[true; 2]; n_all];
    for k in 0..4 {
        let n = steps(at[k], at[(k + 1) % 4]);
        let idx = |i: usize| (at[k] + i) % nb;
        let mut len = vec![0f64; n + 1];
        for i in 0..n {
            len[i + 1] =
                len[i] + f64::from(rest[boundary[idx(i)] as usize].distance(rest[boundary[idx(i + 1)] as usize]));
        }
        let (a, b) = (square[k], square[(k + 1) % 4]);
        // Sides 0 and 2 (bottom, top) keep y; sides 1 and 3 keep x.
        let fixed_axis = if k % 2 == 0 { 1 } else { 0 };
        for i in 0..n {
            let o = nv + idx(i);
            u[o] = a + (b - a) * (len[i] / len[n].max(1e-12));
            free[o][fixed_axis] = false;
            if i == 0 {
                free[o] = [false; 2];
            }
        }
    }
    // 2. Faces in their rest frames: the chart's from 3D, the strip's as rectangles (edge length ×
    //    strip width) split in two.
    let mut fs: Vec<Face> = faces
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| rest[v as usize].as_dvec3() * scale);
            let (e1, e2) = (b - a, c - a);
            let x = e1.normalize_or_zero();
            let y = e1.cross(e2).normalize_or_zero().cross(x);
            Face::new(
                t.map(|v| v as usize),
                [
                    DVec2::ZERO,
                    DVec2::new(e1.length(), 0.0),
                    DVec2::new(e2.dot(x), e2.dot(y)),
                ],
            )
        })
        .collect();
    let real_faces = fs.len();
    for i in 0..nb {
        let j = (i + 1) % nb;
        let (bi, bj) = (boundary[i] as usize, boundary[j] as usize);
        let l = f64::from(rest[bi].distance(rest[bj])) * scale;
        let (oi, oj) = (nv + i, nv + j);
        fs.push(Face::new(
            [bi, oi, oj],
            [DVec2::new(0.0, strip), DVec2::ZERO, DVec2::new(l, 0.0)],
        ));
        fs.push(Face::new(
            [bi, oj, bj],
            [DVec2::new(0.0, strip), DVec2::new(l, 0.0), DVec2::new(l, strip)],
        ));
    }
    // 3. Tutte: every chart vertex at the mean of its neighbours (uniform weights), the ring fixed.
    let mut nbr: Vec<Vec<usize>> = vec![Vec::new(); n_all];
    for f in &fs {
        for k in 0..3 {
            let (a, b) = (f.v[k], f.v[(k + 1) % 3]);
            if !nbr[a].contains(&b) {
                nbr[a].push(b);
                nbr[b].push(a);
            }
        }
    }
    let centre = (square[0] + square[2]) * 0.5;
    u[..nv].iter_mut().for_each(|p| *p = centre);
    let mask: Vec<[bool; 2]> = (0..n_all).map(|v| [v < nv; 2]).collect();
    let laplacian = |x: &[DVec2], out: &mut [DVec2]| {
        for v in 0..n_all {
            out[v] = x[v] * nbr[v].len() as f64 - nbr[v].iter().map(|&w| x[w]).sum::<DVec2>();
        }
    };
    let diag: Vec<DVec2> = nbr.iter().map(|n| DVec2::splat(n.len().max(1) as f64)).collect();
    let zero = vec![DVec2::ZERO; n_all];
    // Solved loosely first (the theorem needs the exact solution, tiny faces may still be flipped in an
    // inexact one), then tighter while any face is flipped.
    for tol in [1e-8, 1e-11, 1e-14] {
        conjugate_gradients(&laplacian, &zero, &mut u, &mask, &diag, tol, 20 * n_all.max(50));
        if let Some(f) = fs.iter().position(|face| signed_area(&u, face.v) <= 0.0) {
            if tol <= 1e-14 {
                return Err(FlattenError::TutteFold(f));
            }
        } else {
            break;
        }
    }
    let area_sum: f64 = fs[..real_faces].iter().map(|f| f.area).sum::<f64>().max(1e-30);
    let mut stats = FlattenStats {
        energy_tutte: energy(&fs[..real_faces], &u) / area_sum,
        ..FlattenStats::default()
    };
    // 4. SLIM.
    let mut e = energy(&fs, &u);
    let mut target = u.clone();
    let mut dir = vec![DVec2::ZERO; n_all];
    for it in 0..opt.max_iterations {
        // Per face: M = WᵀW (the SLIM weights) and the closest rotation R.
        let proxy: Vec<([f64; 3], [[f64; 2]; 2])> = fs.iter().map(|f| slim_weights(jacobian(f, &u))).collect();
        let apply = |x: &[DVec2], out: &mut [DVec2]| {
            out.iter_mut().for_each(|o| *o = DVec2::ZERO);
            for (f, (m, _)) in fs.iter().zip(&proxy) {
                let t = mat_mul_sym(m, jacobian(f, x));
                for k in 0..3 {
                    out[f.v[k]] += mat_vec(t, f.g[k]) * f.area;
                }
            }
        };
        let mut rhs = vec![DVec2::ZERO; n_all];
        let mut diag = vec![DVec2::ZERO; n_all];
        for (f, (m, r)) in fs.iter().zip(&proxy) {
            let t = mat_mul_sym(m, *r);
            for k in 0..3 {
                rhs[f.v[k]] += mat_vec(t, f.g[k]) * f.area;
                diag[f.v[k]] += DVec2::new(m[0], m[2]) * f.g[k].length_squared() * f.area;
            }
        }
        target.copy_from_slice(&u);
        conjugate_gradients(&apply, &rhs, &mut target, &free, &diag, CG_TOL, CG_ITER);
        for v in 0..n_all {
            dir[v] = target[v] - u[v];
        }
        let mut t = (0.9 * max_step(&fs, &u, &dir)).min(1.0);
        let mut moved = None;
        for _ in 0..40 {
            let cand: Vec<DVec2> = u.iter().zip(&dir).map(|(p, d)| *p + *d * t).collect();
            let ec = energy(&fs, &cand);
            if ec < e {
                moved = Some((cand, ec));
                break;
            }
            t *= 0.5;
        }
        stats.iterations = it + 1;
        let Some((cand, ec)) = moved else { break };
        let gain = (e - ec) / e;
        u = cand;
        e = ec;
        if gain < opt.tolerance {
            break;
        }
    }
    stats.energy = energy(&fs[..real_faces], &u) / area_sum;
    Ok((u[..nv].iter().map(|p| p.as_vec2()).collect(), stats))
}

fn signed_area(u: &[DVec2], v: [usize; 3]) -> f64 {
    (u[v[1]] - u[v[0]]).perp_dot(u[v[2]] - u[v[0]]) * 0.5
}

/// J (row-major 2×2: rows d(u_x), d(u_y)) of face `f` under positions `u`.
fn jacobian(f: &Face, u: &[DVec2]) -> [[f64; 2]; 2] {
    let mut j = [[0.0; 2]; 2];
    for k in 0..3 {
        let (p, g) = (u[f.v[k]], f.g[k]);
        j[0][0] += p.x * g.x;
        j[0][1] += p.x * g.y;
        j[1][0] += p.y * g.x;
        j[1][1] += p.y * g.y;
    }
    j
}

/// Symmetric Dirichlet energy Σ A (‖J‖² + ‖J⁻¹‖²); infinite if a face is flipped or degenerate.
fn energy(fs: &[Face], u: &[DVec2]) -> f64 {
    let mut e = 0.0;
    for f in fs {
        let j = jacobian(f, u);
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        if det <= 0.0 {
            return f64::INFINITY;
        }
        let s = j[0][0] * j[0][0] + j[0][1] * j[0][1] + j[1][0] * j[1][0] + j[1][1] * j[1][1];
        e += f.area * (s + s / (det * det));
    }
    e
}

/// SLIM proxy of the symmetric Dirichlet energy at J: the weight M = WᵀW (symmetric, stored
/// [m00, m01, m11]) and the closest rotation R. With J = U diag(σ) Vᵀ, W = U diag(w) Uᵀ and
/// w² = f'(σ) / (2(σ − 1)) = (1 + σ)(1 + σ²) / σ³ for f(σ) = σ² + σ⁻².
fn slim_weights(j: [[f64; 2]; 2]) -> ([f64; 3], [[f64; 2]; 2]) {
    let (a, b, c, d) = (j[0][0], j[0][1], j[1][0], j[1][1]);
    let (e, f, g, h) = ((a + d) * 0.5, (a - d) * 0.5, (c + b) * 0.5, (c - b) * 0.5);
    let (q, r) = (e.hypot(h), f.hypot(g));
    let (s1, s2) = (q + r, (q - r).max(1e-12));
    let (a1, a2) = (g.atan2(f), h.atan2(e));
    // J = Rot(φ) diag(s1, s2) Rot(θ); U = Rot(φ); the closest rotation is Rot(φ + θ) = Rot(a2).
    let phi = (a2 + a1) * 0.5;
    let w2 = |s: f64| (1.0 + s) * (1.0 + s * s) / (s * s * s);
    let (w1, w2) = (w2(s1), w2(s2));
    let (cp, sp) = (phi.cos(), phi.sin());
    // M = U diag(w1, w2) Uᵀ.
    let m = [
        w1 * cp * cp + w2 * sp * sp,
        (w1 - w2) * cp * sp,
        w1 * sp * sp + w2 * cp * cp,
    ];
    let (cr, sr) = (a2.cos(), a2.sin());
    (m, [[cr, -sr], [sr, cr]])
}

fn mat_mul_sym(m: &[f64; 3], j: [[f64; 2]; 2]) -> [[f64; 2]; 2] {
    [
        [m[0] * j[0][0] + m[1] * j[1][0], m[0] * j[0][1] + m[1] * j[1][1]],
        [m[1] * j[0][0] + m[2] * j[1][0], m[1] * j[0][1] + m[2] * j[1][1]],
    ]
}

fn mat_vec(t: [[f64; 2]; 2], g: DVec2) -> DVec2 {
    DVec2::new(t[0][0] * g.x + t[0][1] * g.y, t[1][0] * g.x + t[1][1] * g.y)
}

/// Largest t such that no face flips on the way from `u` to `u + t d` (∞ if none ever does).
fn max_step(fs: &[Face], u: &[DVec2], d: &[DVec2]) -> f64 {
    let mut best = f64::INFINITY;
    for f in fs {
        let [i, j, k] = f.v;
        let (e1, e2) = (u[j] - u[i], u[k] - u[i]);
        let (f1, f2) = (d[j] - d[i], d[k] - d[i]);
        // Twice the signed area along the step: a t² + b t + c, c > 0.
        let (a, b, c) = (f1.perp_dot(f2), e1.perp_dot(f2) + f1.perp_dot(e2), e1.perp_dot(e2));
        let t = smallest_positive_root(a, b, c);
        best = best.min(t);
    }
    best
}

fn smallest_positive_root(a: f64, b: f64, c: f64) -> f64 {
    let mut best = f64::INFINITY;
    if a.abs() < 1e-14 * (b.abs() + c.abs()) {
        if b < 0.0 {
            best = -c / b;
        }
        return best;
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return best;
    }
    let sq = disc.sqrt();
    // Numerically stable pair of roots.
    let q = -0.5 * (b + b.signum() * sq);
    for t in [q / a, if q != 0.0 { c / q } else { f64::INFINITY }] {
        if t > 0.0 {
            best = best.min(t);
        }
    }
    best
}

/// Jacobi-preconditioned conjugate gradients for `apply(x) = b` over the coordinates `free` marks,
/// the others held at their values in `x` (their residual is ignored).
fn conjugate_gradients(
    apply: &dyn Fn(&[DVec2], &mut [DVec2]),
    b: &[DVec2],
    x: &mut [DVec2],
    free: &[[bool; 2]],
    diag: &[DVec2],
    tol: f64,
    max_iter: usize,
) {
    let n = x.len();
    let mask = |v: &mut [DVec2]| {
        for (p, f) in v.iter_mut().zip(free) {
            if !f[0] {
                p.x = 0.0;
            }
            if !f[1] {
                p.y = 0.0;
            }
        }
    };
    let dot = |a: &[DVec2], b: &[DVec2]| a.iter().zip(b).map(|(p, q)| p.dot(*q)).sum::<f64>();
    let precond = |r: &[DVec2], z: &mut [DVec2]| {
        for i in 0..n {
            z[i] = r[i] / diag[i].max(DVec2::splat(1e-30));
        }
    };
    let mut ax = vec![DVec2::ZERO; n];
    apply(x, &mut ax);
    let mut r: Vec<DVec2> = b.iter().zip(&ax).map(|(b, a)| *b - *a).collect();
    mask(&mut r);
    let mut bm = b.to_vec();
    mask(&mut bm);
    let b2 = dot(&bm, &bm).max(dot(&r, &r)).max(1e-300);
    let mut z = vec![DVec2::ZERO; n];
    precond(&r, &mut z);
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let mut ap = vec![DVec2::ZERO; n];
    for _ in 0..max_iter {
        if dot(&r, &r) <= tol * tol * b2 {
            break;
        }
        apply(&p, &mut ap);
        mask(&mut ap);
        let pap = dot(&p, &ap);
        if pap <= 0.0 {
            break;
        }
        let alpha = rz / pap;
        for i in 0..n {
            x[i] += p[i] * alpha;
            r[i] -= ap[i] * alpha;
        }
        precond(&r, &mut z);
        let rz2 = dot(&r, &z);
        let beta = rz2 / rz;
        rz = rz2;
        for i in 0..n {
            p[i] = z[i] + p[i] * beta;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_svd_proxy_of_a_rotation_is_itself_with_weight_four() {
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        let (m, r) = slim_weights([[c, -s], [s, c]]);
        assert!((m[0] - 4.0).abs() < 1e-9 && m[1].abs() < 1e-9 && (m[2] - 4.0).abs() < 1e-9);
        assert!((r[0][0] - c).abs() < 1e-12 && (r[1][0] - s).abs() < 1e-12);
    }

    #[test]
    fn a_flat_grid_flattens_to_the_square_isometrically() {
        // An n × n grid of unit squares in the plane z = 0: the square map is a similarity.
        let n = 6;
        let rest: Vec<Vec3> = (0..=n)
            .flat_map(|i| (0..=n).map(move |j| Vec3::new(j as f32, i as f32, 0.0)))
            .collect();
        let id = |i: usize, j: usize| (i * (n + 1) + j) as u32;
        let mut faces = Vec::new();
        for i in 0..n {
            for j in 0..n {
                faces.push([id(i, j), id(i, j + 1), id(i + 1, j + 1)]);
                faces.push([id(i, j), id(i + 1, j + 1), id(i + 1, j)]);
            }
        }
        let mut boundary: Vec<u32> = (0..n).map(|j| id(0, j)).collect();
        boundary.extend((0..n).map(|i| id(i, n)));
        boundary.extend((0..n).map(|j| id(n, n - j)));
        boundary.extend((0..n).map(|i| id(n - i, 0)));
        let opt = FlattenOptions {
            lo: 10.0,
            hi: 70.0,
            strip: 1.0,
            max_iterations: 50,
            tolerance: 1e-9,
        };
        let corners = [id(0, 0), id(0, n), id(n, n), id(n, 0)];
        let (uv, stats) = flatten_to_square(&rest, &faces, &boundary, corners, &opt).unwrap();
        // Inside the 1-unit strip: the square [11, 69]², 58 / 6 units per grid step. Only the strip's
        // corners are not at rest, so the chart is all but exactly that similarity.
        let step = 58.0 / n as f32;
        for (p, q) in rest.iter().zip(&uv) {
            let want = Vec2::new(11.0 + p.x * step, 11.0 + p.y * step);
            assert!(want.distance(*q) < 0.3, "{want} vs {q}");
        }
        assert!((stats.energy - 4.0).abs() < 1e-2, "{stats:?}");
        // Corners out of order are refused.
        let bad = [corners[0], corners[2], corners[1], corners[3]];
        assert_eq!(
            flatten_to_square(&rest, &faces, &boundary, bad, &opt).err(),
            Some(FlattenError::CornerOrder)
        );
    }

    #[test]
    fn a_stretched_start_relaxes_without_ever_flipping() {
        // A strip 4 × 1 put on a square must stretch; SLIM keeps every face positive and lowers the
        // energy well below Tutte's.
        let (nx, ny) = (16, 4);
        let rest: Vec<Vec3> = (0..=ny)
            .flat_map(|i| (0..=nx).map(move |j| Vec3::new(j as f32 * 0.25, i as f32 * 0.25, 0.0)))
            .collect();
        let id = |i: usize, j: usize| (i * (nx + 1) + j) as u32;
        let mut faces = Vec::new();
        for i in 0..ny {
            for j in 0..nx {
                faces.push([id(i, j), id(i, j + 1), id(i + 1, j + 1)]);
                faces.push([id(i, j), id(i + 1, j + 1), id(i + 1, j)]);
            }
        }
        let mut boundary: Vec<u32> = (0..nx).map(|j| id(0, j)).collect();
        boundary.extend((0..ny).map(|i| id(i, nx)));
        boundary.extend((0..nx).map(|j| id(ny, nx - j)));
        boundary.extend((0..ny).map(|i| id(ny - i, 0)));
        let corners = [id(0, 0), id(0, nx), id(ny, nx), id(ny, 0)];
        let opt = FlattenOptions {
            lo: 0.0,
            hi: 1.0,
            strip: 0.01,
            max_iterations: 200,
            tolerance: 1e-9,
        };
        let (uv, stats) = flatten_to_square(&rest, &faces, &boundary, corners, &opt).unwrap();
        let u: Vec<DVec2> = uv.iter().map(|p| p.as_dvec2()).collect();
        assert!(faces.iter().all(|f| signed_area(&u, f.map(|v| v as usize)) > 0.0));
        // Scaled to the square's area the strip is 2 × 1/2; a uniform map onto the square (σ = 1/2 along,
        // 2 across) is the optimum, 1/4 + 4 + 4 + 1/4, less what the virtual strip takes up.
        assert!((stats.energy - 8.5).abs() < 0.3, "{stats:?}");
    }
}
