//! Texture coordinates for the caches: a garment's own UVs carried onto its registered mesh, and, for
//! garments without any (the built-in ones, raw meshes without `vt`), a texturing layout made from the
//! atlas: the garment's front and back pieces, each cropped to its own box and packed into the unit
//! square at one scale, like the panels of a sewing pattern. (The atlas itself maps
//! the whole body into two halves; a garment covers a small part of them, so its texture would waste
//! most of its texels.)

use glam::{Vec2, Vec3};

use crate::garment::mesh::CornerUv;
use crate::garment::register::{TriangleGrid, closest_on_triangle};
use crate::uv::atlas::{NO_HALF, UvAtlas};

/// Gap between the packed pieces and around them, as a share of the square's side.
const MARGIN: f32 = 0.02;

/// The atlas-derived texturing layout of a mesh whose vertex `i` is topology vertex `vertices[i]` and
/// face `f` (`faces`, local indices) is topology face `topology_faces[f]`. UVs with v up (OBJ, USD).
/// Faces the atlas leaves out (on the body: head, hands and feet, which no garment covers) become
/// pieces of their own, one per connected part, each the front view of `rest` ([N] local positions;
/// its front and back share texels), or collapse to a corner without `rest`. The pieces are packed
/// into the unit square by shelves at the largest scale that fits, one scale for all.
pub fn atlas_layout(
    atlas: &UvAtlas,
    vertices: &[u32],
    faces: &[[u32; 3]],
    topology_faces: &[u32],
    rest: Option<&[Vec3]>,
) -> CornerUv {
    // The atlas is H × W = 2W × W with the halves stacked: v · 2 makes its units isotropic (one half
    // is then the unit square).
    let atlas_uv = |half: u8, v: usize| {
        let uv = atlas.uv[half as usize][vertices[v] as usize];
        if uv.is_finite() {
            Vec2::new(uv.x, 2.0 * uv.y)
        } else {
            Vec2::ZERO
        }
    };
    let half_of = |f: usize| {
        atlas
            .face_half
            .get(topology_faces[f] as usize)
            .copied()
            .unwrap_or(NO_HALF)
    };
    // Metres per atlas unit (from the areas of the faces the atlas holds), so that the front-view
    // pieces have the texel density of the others.
    let (mut a3, mut a2) = (0.0f64, 0.0f64);
    if let Some(r) = rest {
        for (f, t) in faces.iter().enumerate() {
            let h = half_of(f);
            if h == NO_HALF {
                continue;
            }
            let [p, q, w] = t.map(|v| r[v as usize]);
            a3 += 0.5 * (q - p).cross(w - p).length() as f64;
            let [p, q, w] = t.map(|v| atlas_uv(h, v as usize));
            a2 += 0.5 * (q - p).perp_dot(w - p).abs() as f64;
        }
    }
    let metres_per_unit = if a2 > 0.0 && a3 > 0.0 {
        (a3 / a2).sqrt() as f32
    } else {
        1.0
    };
    // Pieces: 0 front, 1 back, then one per connected part of the faces the atlas leaves out.
    let out_faces: Vec<[u32; 3]> = (0..faces.len())
        .filter(|&f| half_of(f) == NO_HALF)
        .map(|f| faces[f])
        .collect();
    let (part, parts) = crate::garment::mesh::components(vertices.len(), &out_faces);
    let pieces = 2 + parts;
    // Per corner: its piece and its position in that piece, v down like the atlas.
    let corner = |f: usize, k: usize| -> (usize, Vec2) {
        let v = faces[f][k] as usize;
        match half_of(f) {
            NO_HALF => (
                2 + part[v] as usize,
                rest.map_or(Vec2::ZERO, |r| Vec2::new(r[v].x, -r[v].y) / metres_per_unit),
            ),
            h => (h as usize, atlas_uv(h, v)),
        }
    };
    let mut lo = vec![Vec2::splat(f32::INFINITY); pieces];
    let mut hi = vec![Vec2::splat(f32::NEG_INFINITY); pieces];
    for f in 0..faces.len() {
        for k in 0..3 {
            let (h, uv) = corner(f, k);
            lo[h] = lo[h].min(uv);
            hi[h] = hi[h].max(uv);
        }
    }
    let size: Vec<Vec2> = (0..pieces).map(|h| (hi[h] - lo[h]).max(Vec2::ZERO)).collect();
    let used: Vec<usize> = (0..pieces).filter(|&h| lo[h].x <= hi[h].x).collect();
    let (scale, origin) = pack(&used, &size);
    let mut values = Vec::new();
    let mut indices = Vec::with_capacity(3 * faces.len());
    let mut seen = std::collections::HashMap::new();
    for (f, tri) in faces.iter().enumerate() {
        for (k, &v) in tri.iter().enumerate() {
            let (h, uv) = corner(f, k);
            let i = *seen.entry((h, v)).or_insert_with(|| {
                let p = origin[h] + (uv - lo[h]) * scale;
                // The atlas's v counts rows down; texture v counts up.
                values.push(Vec2::new(p.x, 1.0 - p.y));
                values.len() as u32 - 1
            });
            indices.push(i);
        }
    }
    CornerUv { values, indices }
}

/// Shelf packing of boxes `size[h]` (`h` in `used`) into the unit square with [`MARGIN`] between and
/// around them: tallest first, left to right, a new shelf when a row is full; the scale is the largest
/// (bisected) at which every box fits. Returns the scale and each box's top-left corner.
fn pack(used: &[usize], size: &[Vec2]) -> (f32, Vec<Vec2>) {
    let mut order = used.to_vec();
    order.sort_by(|&a, &b| size[b].y.total_cmp(&size[a].y));
    let place = |s: f32| -> Option<Vec<Vec2>> {
        let mut at = vec![Vec2::ZERO; size.len()];
        let (mut x, mut y, mut shelf) = (MARGIN, MARGIN, 0.0f32);
        for &h in &order {
            let b = size[h] * s;
            if x + b.x + MARGIN > 1.0 && x > MARGIN {
                (x, y, shelf) = (MARGIN, y + shelf + MARGIN, 0.0);
            }
            if x + b.x + MARGIN > 1.0 + 1e-6 || y + b.y + MARGIN > 1.0 + 1e-6 {
                return None;
            }
            at[h] = Vec2::new(x, y);
            x += b.x + MARGIN;
            shelf = shelf.max(b.y);
        }
        Some(at)
    };
    let largest = used.iter().map(|&h| size[h].max_element()).fold(1e-9, f32::max);
    let (mut lo, mut hi) = (0.0f32, (1.0 - 2.0 * MARGIN) / largest);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if place(mid).is_some() { lo = mid } else { hi = mid }
    }
    (lo, place(lo).unwrap_or_else(|| vec![Vec2::splat(MARGIN); size.len()]))
}

/// Carry `src`'s UVs onto the mesh `dst` lying on (or near) the same surface: each destination face
/// takes one source face, the one its corners lie closest to (so a face never straddles a seam), and
/// each of its
/// corners the UV that face's corner UVs give at the corner's barycentric coordinates in the face's
/// plane (extrapolated a little past the face's edges, which keeps a chart's UVs linear across it).
/// Exact where the source UVs are a linear function of position on a plane.
pub fn transfer(
    src: &[Vec3],
    src_faces: &[[u32; 3]],
    src_uv: &CornerUv,
    dst: &[Vec3],
    dst_faces: &[[u32; 3]],
) -> CornerUv {
    let (lo, hi) = src
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(l, h), p| (l.min(*p), h.max(*p)));
    // A cell of about twice the mean edge; the search grows until it finds a face.
    let mean_edge = src_faces
        .iter()
        .map(|f| src[f[0] as usize].distance(src[f[1] as usize]))
        .sum::<f32>()
        / src_faces.len().max(1) as f32;
    let cell = (2.0 * mean_edge).max(1e-4);
    let grid = TriangleGrid::new(src, src_faces, cell);
    let reach = (hi - lo).length().max(cell);
    // Nearest source face to a point, searching outward until one is found.
    let nearest = |p: Vec3| -> Option<usize> {
        let mut r = cell;
        loop {
            if let Some((sf, ..)) = grid.closest(p, r) {
                return Some(sf as usize);
            }
            if r > reach {
                return None;
            }
            r *= 2.0;
        }
    };
    let mut values = Vec::with_capacity(3 * dst_faces.len());
    for f in dst_faces {
        let corners = f.map(|i| dst[i as usize]);
        let c = (corners[0] + corners[1] + corners[2]) / 3.0;
        // Candidates: the faces nearest the centroid and each corner; the one the three corners lie
        // closest to (summed squared distance) is the face this one lies on. The centroid's alone
        // would pick a neighbour wherever the two meshes differ by more than a fraction of an edge.
        let fit = |sf: usize| -> f32 {
            let [a, b, t] = src_faces[sf].map(|i| src[i as usize]);
            corners
                .iter()
                .map(|&p| {
                    let w = closest_on_triangle(p, a, b, t);
                    p.distance_squared(a * w[0] + b * w[1] + t * w[2])
                })
                .sum()
        };
        let hit = [c, corners[0], corners[1], corners[2]]
            .into_iter()
            .filter_map(nearest)
            .min_by(|&x, &y| fit(x).total_cmp(&fit(y)));
        for &v in f {
            let uv = match hit {
                Some(sf) => {
                    let [a, b, cc] = src_faces[sf].map(|i| src[i as usize]);
                    let w = barycentric(dst[v as usize], a, b, cc);
                    let t = &src_uv.indices[3 * sf..3 * sf + 3];
                    let u = |k: usize| src_uv.values[t[k] as usize];
                    u(0) * w[0] + u(1) * w[1] + u(2) * w[2]
                }
                None => Vec2::ZERO,
            };
            values.push(uv);
        }
    }
    // Corners of one vertex with the same UV share a value.
    let mut out = CornerUv {
        values: Vec::new(),
        indices: Vec::with_capacity(values.len()),
    };
    let mut seen = std::collections::HashMap::new();
    for (k, uv) in values.iter().enumerate() {
        let v = dst_faces[k / 3][k % 3];
        let key = (v, uv.x.to_bits(), uv.y.to_bits());
        let i = *seen.entry(key).or_insert_with(|| {
            out.values.push(*uv);
            out.values.len() as u32 - 1
        });
        out.indices.push(i);
    }
    out
}

/// Barycentric coordinates of `p` projected onto the plane of (a, b, c), not clamped to the triangle.
fn barycentric(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> [f32; 3] {
    let (e0, e1, d) = (b - a, c - a, p - a);
    let (d00, d01, d11) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
    let (d20, d21) = (d.dot(e0), d.dot(e1));
    let den = d00 * d11 - d01 * d01;
    if den.abs() < 1e-20 {
        return [1.0, 0.0, 0.0];
    }
    let v = (d11 * d20 - d01 * d21) / den;
    let w = (d00 * d21 - d01 * d20) / den;
    [1.0 - v - w, v, w]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An n × n grid of unit squares in the z = 0 plane, two triangles each.
    fn grid(n: usize, step: f32, offset: Vec3) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut v = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                v.push(offset + Vec3::new(i as f32 * step, j as f32 * step, 0.0));
            }
        }
        let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
        let mut f = Vec::new();
        for j in 0..n {
            for i in 0..n {
                f.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                f.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        (v, f)
    }

    #[test]
    fn a_linear_uv_field_transfers_exactly_and_seams_stay_apart() {
        // Source: a 4 × 4 grid with UV = an affine map of (x, y); a second chart on its right half
        // (faces with x > 2) gets another map, so the vertices on x = 2 are a seam.
        let (src, sf) = grid(4, 1.0, Vec3::ZERO);
        let left = |p: Vec3| Vec2::new(0.1 + 0.2 * p.x - 0.05 * p.y, 0.3 + 0.15 * p.y);
        let right = |p: Vec3| Vec2::new(0.9 - 0.1 * p.x, 0.2 * p.y + 0.01 * p.x);
        let mut uv = CornerUv {
            values: vec![],
            indices: vec![],
        };
        for f in &sf {
            let cx = f.iter().map(|&i| src[i as usize].x).sum::<f32>() / 3.0;
            for &i in f {
                let p = src[i as usize];
                uv.values.push(if cx < 2.0 { left(p) } else { right(p) });
                uv.indices.push(uv.values.len() as u32 - 1);
            }
        }
        // Destination: a finer grid over the same square, a hair off the plane.
        let (dst, df) = grid(8, 0.5, Vec3::new(0.0, 0.0, 1e-3));
        let out = transfer(&src, &sf, &uv, &dst, &df);
        assert_eq!(out.indices.len(), 3 * df.len());
        let mut worst = 0f32;
        for (k, &i) in out.indices.iter().enumerate() {
            let f = df[k / 3];
            let cx = f.iter().map(|&i| dst[i as usize].x).sum::<f32>() / 3.0;
            let p = dst[f[k % 3] as usize];
            let want = if cx < 2.0 { left(p) } else { right(p) };
            worst = worst.max((out.values[i as usize] - want).abs().max_element());
        }
        assert!(worst < 1e-5, "transferred UVs off by {worst}");
        // A vertex on the seam has two UVs (one per chart), one elsewhere.
        let on_seam = dst.iter().position(|p| p.x == 2.0 && p.y == 2.0).unwrap() as u32;
        let uvs_of = |v: u32| {
            let mut s: Vec<u32> = (0..out.indices.len())
                .filter(|&k| df[k / 3][k % 3] == v)
                .map(|k| out.indices[k])
                .collect();
            s.sort_unstable();
            s.dedup();
            s.len()
        };
        assert_eq!(uvs_of(on_seam), 2);
        assert_eq!(uvs_of(0), 1);
    }

    #[test]
    fn the_atlas_layout_packs_both_halves_into_the_unit_square_without_overlap() {
        // A toy atlas: four vertices, two faces, one per half.
        let atlas = UvAtlas {
            topology: crate::garment::TopologyKind::Body,
            uv: [
                vec![Vec2::new(0.1, 0.1), Vec2::new(0.3, 0.1), Vec2::new(0.1, 0.4), Vec2::NAN],
                vec![Vec2::NAN, Vec2::new(0.6, 0.2), Vec2::new(0.7, 0.2), Vec2::new(0.6, 0.3)],
            ],
            face_half: vec![0, 1],
        };
        let out = atlas_layout(&atlas, &[0, 1, 2, 3], &[[0, 1, 2], [1, 2, 3]], &[0, 1], None);
        assert_eq!(out.indices.len(), 6);
        // Vertices 1 and 2 are in both faces, in different halves: two UVs each (a seam).
        assert_eq!(out.values.len(), 6);
        for uv in &out.values {
            assert!(
                uv.min_element() >= MARGIN - 1e-6 && uv.max_element() <= 1.0 - MARGIN + 1e-6,
                "{uv}"
            );
        }
        // Front box (0.2 × 0.3 in the atlas, 0.2 × 0.6 isotropic: v counts double) is the taller, so
        // it fills the square's height; the back box (0.1 × 0.2) sits to its right on the same shelf.
        let front_u: Vec<f32> = out.indices[..3].iter().map(|&i| out.values[i as usize].x).collect();
        let back_u: Vec<f32> = out.indices[3..].iter().map(|&i| out.values[i as usize].x).collect();
        let front_v: Vec<f32> = out.indices[..3].iter().map(|&i| out.values[i as usize].y).collect();
        let ext = |v: &[f32]| v.iter().copied().fold(f32::MIN, f32::max) - v.iter().copied().fold(f32::MAX, f32::min);
        assert!((ext(&front_v) - (1.0 - 2.0 * MARGIN)).abs() < 1e-4, "{front_v:?}");
        let fmax = front_u.iter().copied().fold(f32::MIN, f32::max);
        let bmin = back_u.iter().copied().fold(f32::MAX, f32::min);
        assert!((bmin - fmax - MARGIN).abs() < 1e-4, "{fmax} {bmin}");
        // One scale, isotropic: u and v extents of the front are 0.2 : 0.6, and the back's u extent
        // over its atlas extent equals the front's.
        assert!((ext(&front_u) / ext(&front_v) - 1.0 / 3.0).abs() < 1e-4);
        assert!((ext(&front_u) / 0.2 - ext(&back_u) / 0.1).abs() < 1e-4);
        // v is flipped: atlas row 0.1 (top) lands above row 0.4.
        let v_of = |k: usize| out.values[out.indices[k] as usize].y;
        assert!(v_of(0) > v_of(2));
    }
}
