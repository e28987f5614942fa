//! The front/back UV atlas (DESIGN.md §2): H × W = 512 × 256, the front half in rows 0..256 and the back
//! half in rows 256..512, each 256 × 256. One atlas per topology, made once from the default body.
//!
//! Both topologies are laid out the same way: the atlas surface (body topology: the body without head,
//! hands and feet; skirt topology: the whole tube) is cut along side seams into a front and a back
//! chart, each a topological disk ([`chart`]); each chart is flattened onto its half's square with a
//! 3-pixel margin ([`flatten`]: Tutte's embedding with the boundary on the square, then symmetric
//! Dirichlet SLIM steps that never flip a face, boundary vertices sliding along the square's sides).
//! Seam vertices belong to both charts and so have a UV in both halves. The front reads as the body
//! seen from the front (its left on the image's right), the back as seen from behind.
//!
//! Body: the seam follows the sides of the bones (torso: the spine; limbs: the segment between their
//! joints; blended by smoothed skinning weights), so it runs over the shoulders, along the top and bottom
//! of the arms, down the flanks and the outer and inner legs. The square's corners are the middles of
//! the wrist and ankle rims: the arms go to the top corners, the legs to the bottom ones, the neck rim
//! lies on the top side and the crotch on the bottom side. Skirt: the tube's seams at ±90° run from
//! corner to corner, the waist on the top side and the hem on the bottom side.

use glam::{Vec2, Vec3};

use crate::garment::parts::{Landmarks, MissingJoint};
use crate::garment::skirt::{self, RINGS, SEGMENTS};
use crate::garment::{Topology, TopologyKind};
use crate::model::BodyModel;
use crate::uv::chart::{self, Chart, ChartError};
use crate::uv::flatten::{self, FlattenError, FlattenOptions};

pub const HEIGHT: usize = 512;
pub const WIDTH: usize = 256;
/// Rows of one half.
pub const HALF: usize = 256;
/// Face not in the atlas.
pub const NO_HALF: u8 = u8::MAX;
/// Empty border of each half, pixels at 512 × 256 (a quarter pixel at 64 × 32, so the lowest resolution
/// still uses almost all of its pixels), and the rest width of the virtual strip between it and the
/// chart's boundary ([`flatten`]).
const MARGIN: f32 = 2.0;
const STRIP: f32 = 1.0;
/// SLIM steps per chart at most (it settles in far fewer; see notes/atlas.md).
const SLIM_ITERATIONS: usize = 300;
const TOLERANCE: f64 = 1e-5;

/// An atlas that could not be made.
#[derive(Debug, thiserror::Error)]
pub enum AtlasError {
    #[error(transparent)]
    MissingJoint(#[from] MissingJoint),
    #[error("cutting the atlas surface into front and back")]
    Chart(#[from] ChartError),
    #[error("no wrist or ankle rim on the {half} chart's boundary to put a corner of the square on")]
    Corners { half: &'static str },
    #[error("flattening the {half} chart")]
    Flatten {
        half: &'static str,
        #[source]
        source: FlattenError,
    },
}

/// Per-vertex UVs in the two halves and the half of every face.
#[derive(Clone, Debug, PartialEq)]
pub struct UvAtlas {
    pub topology: TopologyKind,
    /// [2][V] UV of each vertex in the front (0) and back (1) half, normalised to the full atlas
    /// (u = column / W, v = row / H); NaN where the vertex has no face in that half.
    pub uv: [Vec<Vec2>; 2],
    /// [F] 0 front, 1 back, [`NO_HALF`] left out.
    pub face_half: Vec<u8>,
}

/// Quality of a layout.
#[derive(Clone, Debug, Default)]
pub struct AtlasMetrics {
    /// Fraction of the 512 × 256 pixels some face covers.
    pub pixels_used: f32,
    /// Faces whose image is flipped or degenerate (folds).
    pub folded_faces: usize,
    /// Pixels two faces claim (overlaps).
    pub overlap_pixels: usize,
    pub faces: usize,
    /// Largest and 99th-percentile ratio of the two singular values of a face's 3D → image map
    /// (1 = conformal).
    pub worst_anisotropy: f32,
    pub p99_anisotropy: f32,
    /// Mean of that ratio weighted by 3D face area.
    pub mean_anisotropy: f32,
    /// Smallest and largest face area scale relative to the median (1 = equal-area).
    pub area_scale_min: f32,
    pub area_scale_max: f32,
    /// Atlas vertices with no UV in either half.
    pub vertices_without_uv: usize,
}

impl UvAtlas {
    /// The atlas of a topology.
    ///
    /// # Panics
    /// If the topology cannot be cut into two disks and flattened ([`UvAtlas::try_build`] says why);
    /// never for the default body's topologies (`tests/uv_roundtrip.rs`).
    pub fn build(model: &BodyModel, topo: &Topology) -> Result<UvAtlas, MissingJoint> {
        match Self::try_build(model, topo) {
            Ok(a) => Ok(a),
            Err(AtlasError::MissingJoint(e)) => Err(e),
            Err(e) => panic!(
                "UV atlas of the {} topology of `{}`: {e:?}",
                topo.kind.name(),
                model.name
            ),
        }
    }

    /// The atlas of a topology, or why it cannot be made.
    pub fn try_build(model: &BodyModel, topo: &Topology) -> Result<UvAtlas, AtlasError> {
        match topo.kind {
            TopologyKind::Body => body_atlas(model, topo),
            TopologyKind::Skirt => skirt_atlas(topo),
        }
    }

    /// UV of a face's corner in pixel coordinates (x = column, y = row, pixel centres at +0.5) at
    /// resolution `h × w`.
    pub fn corner_px(&self, face_half: u8, vertex: u32, h: usize, w: usize) -> Vec2 {
        let uv = self.uv[face_half as usize][vertex as usize];
        Vec2::new(uv.x * w as f32, uv.y * h as f32)
    }

    /// Layout metrics against the rest surface `rest` [V] with `faces` [F].
    pub fn metrics(&self, rest: &[Vec3], faces: &[[u32; 3]]) -> AtlasMetrics {
        let mut m = AtlasMetrics::default();
        let (h, w) = (HEIGHT, WIDTH);
        let mut owner = vec![u32::MAX; h * w];
        let mut aniso = Vec::new();
        let mut scale = Vec::new();
        let mut weighted = (0f32, 0f32);
        for (f, tri) in faces.iter().enumerate() {
            let half = self.face_half[f];
            if half == NO_HALF {
                continue;
            }
            m.faces += 1;
            let p = tri.map(|v| self.corner_px(half, v, h, w));
            // Rows grow downward, so a CCW-from-outside face has negative signed area in (col, row).
            let area2 = -(p[1] - p[0]).perp_dot(p[2] - p[0]);
            if area2 <= 0.0 {
                m.folded_faces += 1;
                continue;
            }
            let [a, b, c] = tri.map(|v| rest[v as usize]);
            if let Some((s1, s2)) = singular_values(a, b, c, p) {
                let area3 = (b - a).cross(c - a).length() * 0.5;
                aniso.push(s1 / s2.max(1e-12));
                scale.push(s1 * s2);
                weighted.0 += area3 * s1 / s2.max(1e-12);
                weighted.1 += area3;
            }
            for_each_pixel(p, |x, y, _| {
                let o = &mut owner[y * w + x];
                if *o == u32::MAX {
                    *o = f as u32;
                } else if *o != f as u32 {
                    m.overlap_pixels += 1;
                }
            });
        }
        m.mean_anisotropy = weighted.0 / weighted.1.max(1e-30);
        m.pixels_used = owner.iter().filter(|o| **o != u32::MAX).count() as f32 / (h * w) as f32;
        aniso.sort_by(f32::total_cmp);
        scale.sort_by(f32::total_cmp);
        if !aniso.is_empty() {
            m.worst_anisotropy = *aniso.last().unwrap_or(&1.0);
            m.p99_anisotropy = aniso[(aniso.len() * 99 / 100).min(aniso.len() - 1)];
            let med = scale[scale.len() / 2];
            m.area_scale_min = scale[0] / med;
            m.area_scale_max = scale[scale.len() - 1] / med;
        }
        let mut has = vec![false; rest.len()];
        let mut in_atlas = vec![false; rest.len()];
        for (f, tri) in faces.iter().enumerate() {
            if self.face_half[f] != NO_HALF {
                tri.iter().for_each(|&v| in_atlas[v as usize] = true);
            }
        }
        for (v, flag) in has.iter_mut().enumerate() {
            *flag = self.uv[0][v].is_finite() || self.uv[1][v].is_finite();
        }
        m.vertices_without_uv = (0..rest.len()).filter(|&v| in_atlas[v] && !has[v]).count();
        m
    }
}

/// Singular values of the linear map taking triangle `abc` (3D) to its image `p` (pixels).
pub(crate) fn singular_values(a: Vec3, b: Vec3, c: Vec3, p: [Vec2; 3]) -> Option<(f32, f32)> {
    let e1 = b - a;
    let x = e1.normalize_or_zero();
    let n = e1.cross(c - a);
    if n.length_squared() < 1e-20 {
        return None;
    }
    let y = n.normalize().cross(x);
    // Local 2D coordinates of the 3D triangle.
    let (q1, q2) = (Vec2::new(e1.dot(x), 0.0), Vec2::new((c - a).dot(x), (c - a).dot(y)));
    let (u1, u2) = (p[1] - p[0], p[2] - p[0]);
    // J Q = U → J = U Q⁻¹.
    let det = q1.x * q2.y - q2.x * q1.y;
    if det.abs() < 1e-20 {
        return None;
    }
    let qi = glam::Mat2::from_cols(q1, q2).inverse();
    let j = glam::Mat2::from_cols(u1, u2) * qi;
    let (a11, a12, a21, a22) = (j.x_axis.x, j.y_axis.x, j.x_axis.y, j.y_axis.y);
    let s = a11 * a11 + a12 * a12 + a21 * a21 + a22 * a22;
    let d = (a11 * a22 - a12 * a21).abs();
    let disc = (s * s - 4.0 * d * d).max(0.0).sqrt();
    Some((((s + disc) * 0.5).sqrt(), ((s - disc) * 0.5).max(0.0).sqrt()))
}

/// Visit the pixels whose centres lie inside triangle `p` (pixel coordinates), with barycentrics.
///
/// Watertight: a pixel centre on an edge two faces share goes to exactly one of them (each edge's test
/// is computed from its endpoints in one fixed order, so the two faces see exact negatives, and a tie
/// goes to the face on one fixed side), so pixels two faces claim are real overlaps.
pub fn for_each_pixel(p: [Vec2; 3], mut f: impl FnMut(usize, usize, [f32; 3])) {
    let lo = p[0].min(p[1]).min(p[2]);
    let hi = p[0].max(p[1]).max(p[2]);
    let area = (p[1] - p[0]).perp_dot(p[2] - p[0]);
    if area.abs() < 1e-12 {
        return;
    }
    // Edge k runs from corner k + 1 to corner k + 2 (opposite corner k); its function at c is
    // area × barycentric k.
    let edge = |k: usize, c: Vec2| {
        let (a, b) = (p[(k + 1) % 3], p[(k + 2) % 3]);
        let canonical = (a.x, a.y) < (b.x, b.y);
        let (u, v) = if canonical { (a, b) } else { (b, a) };
        let e = (v - u).perp_dot(c - u);
        if canonical { e } else { -e }
    };
    // A tie belongs to the face whose interior lies on the positive side of the edge in its own
    // orientation when the edge points "down or left" (direction-reversal antisymmetric).
    let owns = |k: usize| {
        let d = p[(k + 2) % 3] - p[(k + 1) % 3];
        let d = if area > 0.0 { d } else { -d };
        d.y > 0.0 || (d.y == 0.0 && d.x < 0.0)
    };
    let own = [owns(0), owns(1), owns(2)];
    for y in (lo.y - 0.5).ceil().max(0.0) as usize..=((hi.y - 0.5).floor().max(-1.0)) as usize {
        for x in (lo.x - 0.5).ceil().max(0.0) as usize..=((hi.x - 0.5).floor().max(-1.0)) as usize {
            let c = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let e = [edge(0, c), edge(1, c), edge(2, c)].map(|e| e * area.signum());
            if (0..3).all(|k| e[k] > 0.0 || (e[k] == 0.0 && own[k])) {
                let (w0, w1) = (e[0] / area.abs(), e[1] / area.abs());
                f(x, y, [w0, w1, 1.0 - w0 - w1]);
            }
        }
    }
}

/// Closest point on segment `a b`, the unit direction of the segment and the distance.
fn on_segment(p: Vec3, a: Vec3, b: Vec3) -> (Vec3, Vec3, f32) {
    let d = b - a;
    let t = ((p - a).dot(d) / d.length_squared().max(1e-12)).clamp(0.0, 1.0);
    let c = a + d * t;
    (c, d.normalize_or_zero(), p.distance(c))
}

/// First front/back labelling of the body's faces: each vertex is on the front or the back of the bone
/// it follows (torso: the spine, limbs: the segment between their joints), blending bones by skinning
/// weights smoothed over the mesh so the side seams run smoothly across shoulders and hips. Faces with a
/// corner in the head, hands or feet are left out.
fn body_labels(model: &BodyModel, topo: &Topology, l: &Landmarks) -> Vec<u8> {
    let spine_z = |y: f32| {
        let t = ((y - l.hips.y) / (l.neck.y - l.hips.y)).clamp(0.0, 1.0);
        l.hips.z + (l.neck.z - l.hips.z) * t
    };
    let nv = topo.rest.len();
    let bones: [&[&str]; 9] = [
        &[],
        &["LeftArm", "left_shoulder"],
        &["RightArm", "right_shoulder"],
        // Hand and foot bones follow the forearm and shin: their weights spread into the wrist and ankle
        // rims when smoothed, and must not pull those to the torso's side.
        &[
            "LeftForeArm",
            "LeftHand",
            "LeftFingerBase",
            "LeftHandFinger1",
            "LThumb",
            "left_elbow",
            "left_wrist",
        ],
        &[
            "RightForeArm",
            "RightHand",
            "RightFingerBase",
            "RightHandFinger1",
            "RThumb",
            "right_elbow",
            "right_wrist",
        ],
        &["LeftUpLeg", "left_hip"],
        &["RightUpLeg", "right_hip"],
        &[
            "LeftLeg",
            "LeftFoot",
            "LeftToeBase",
            "left_knee",
            "left_ankle",
            "left_foot",
        ],
        &[
            "RightLeg",
            "RightFoot",
            "RightToeBase",
            "right_knee",
            "right_ankle",
            "right_foot",
        ],
    ];
    let group: Vec<usize> = model
        .joint_names
        .iter()
        .map(|n| bones.iter().position(|b| b.contains(&n.as_str())).unwrap_or(0))
        .collect();
    let k = model.skin.per_vertex;
    let mut w: Vec<[f32; 9]> = (0..nv)
        .map(|v| {
            let mut a = [0f32; 9];
            for s in v * k..(v + 1) * k {
                a[group[model.skin.joints[s] as usize]] += model.skin.weights[s];
            }
            a
        })
        .collect();
    let mut nbr: Vec<Vec<u32>> = vec![Vec::new(); nv];
    for f in &topo.faces {
        for k in 0..3 {
            nbr[f[k] as usize].push(f[(k + 1) % 3]);
        }
    }
    for _ in 0..10 {
        let w0 = w.clone();
        for v in 0..nv {
            if nbr[v].is_empty() {
                continue;
            }
            let mut acc = w0[v];
            for &u in &nbr[v] {
                for (a, b) in acc.iter_mut().zip(&w0[u as usize]) {
                    *a += b;
                }
            }
            let s: f32 = acc.iter().sum();
            w[v] = acc.map(|x| x / s.max(1e-9));
        }
    }
    // Signed depth in front of the bones (+ front, − back).
    let side: Vec<f32> = (0..nv)
        .map(|v| {
            let p = topo.rest[v];
            let mut dz_sum = 0.0;
            for (k, wk) in w[v].iter().enumerate() {
                if *wk <= 1e-4 {
                    continue;
                }
                let s = (k + 1) % 2;
                let (c, axis, _) = match k {
                    0 => (Vec3::new(0.0, p.y, spine_z(p.y)), Vec3::Y, 0.0),
                    1 | 2 => on_segment(p, l.shoulder[s], l.elbow[s]),
                    3 | 4 => on_segment(p, l.elbow[s], l.wrist[s]),
                    5 | 6 => on_segment(p, l.hip[s], l.knee[s]),
                    _ => on_segment(p, l.knee[s], l.ankle[s]),
                };
                let zp = (Vec3::Z - axis * axis.z).normalize_or_zero();
                dz_sum += (p - c).dot(zp) * *wk;
            }
            dz_sum
        })
        .collect();
    topo.faces
        .iter()
        .map(|f| {
            if f.iter().any(|&v| !topo.parts[v as usize].in_atlas()) {
                NO_HALF
            } else if f.iter().map(|&v| side[v as usize]).sum::<f32>() >= 0.0 {
                0
            } else {
                1
            }
        })
        .collect()
}

/// The middle vertex (by arc length) of the rim run of `chart` whose centroid is nearest `target`.
fn rim_middle(chart: &Chart, rest: &[Vec3], target: Vec3) -> Option<u32> {
    let n = chart.boundary.len();
    // Start after a seam edge so no run wraps around the loop's start.
    let s0 = (0..n).find(|&i| !chart.rim[i])?;
    let mut runs: Vec<Vec<u32>> = Vec::new();
    let mut cur: Vec<u32> = Vec::new();
    for k in 1..=n {
        let i = (s0 + k) % n;
        if chart.rim[i] {
            if cur.is_empty() {
                cur.push(chart.boundary[i]);
            }
            cur.push(chart.boundary[(i + 1) % n]);
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    let centroid = |r: &[u32]| r.iter().map(|&v| rest[v as usize]).sum::<Vec3>() / r.len() as f32;
    let run = runs
        .iter()
        .min_by(|a, b| centroid(a).distance(target).total_cmp(&centroid(b).distance(target)))?;
    let len: Vec<f32> = run
        .windows(2)
        .scan(0.0, |acc, w| {
            *acc += rest[w[0] as usize].distance(rest[w[1] as usize]);
            Some(*acc)
        })
        .collect();
    let total = len.last().copied().unwrap_or(0.0);
    let mid = len.iter().position(|&x| x >= total * 0.5).map_or(0, |i| i + 1);
    Some(run[mid.min(run.len() - 1)])
}

/// Lay out the two charts of `label` on their halves, each filling its square but the margin.
/// `corners[h]`: the vertices at the bottom-left, bottom-right, top-right and top-left of half `h`.
fn layout(
    topo: &Topology,
    mut label: Vec<u8>,
    corners: impl Fn(u8, &Chart) -> Option<[u32; 4]>,
) -> Result<UvAtlas, AtlasError> {
    let charts = chart::split(&topo.faces, &mut label)?;
    let nv = topo.rest.len();
    let mut uv = [vec![Vec2::NAN; nv], vec![Vec2::NAN; nv]];
    for (h, c) in charts.iter().enumerate() {
        let half = if h == 0 { "front" } else { "back" };
        let cs = corners(h as u8, c).ok_or(AtlasError::Corners { half })?;
        // Chart-local vertex ids.
        let mut local = vec![u32::MAX; nv];
        let mut verts = Vec::new();
        let faces: Vec<[u32; 3]> = c
            .faces
            .iter()
            .map(|&f| {
                topo.faces[f as usize].map(|v| {
                    if local[v as usize] == u32::MAX {
                        local[v as usize] = verts.len() as u32;
                        verts.push(v);
                    }
                    local[v as usize]
                })
            })
            .collect();
        let rest: Vec<Vec3> = verts.iter().map(|&v| topo.rest[v as usize]).collect();
        let boundary: Vec<u32> = c.boundary.iter().map(|&v| local[v as usize]).collect();
        let opt = FlattenOptions {
            lo: MARGIN,
            hi: HALF as f32 - MARGIN,
            strip: STRIP,
            max_iterations: SLIM_ITERATIONS,
            tolerance: TOLERANCE,
        };
        let (p, _stats) = flatten::flatten_to_square(&rest, &faces, &boundary, cs.map(|v| local[v as usize]), &opt)
            .map_err(|source| AtlasError::Flatten { half, source })?;
        // Square (x right, y up) → atlas (column, row down), the half's rows.
        for (i, &v) in verts.iter().enumerate() {
            let (col, row) = (p[i].x, HALF as f32 - p[i].y + (h * HALF) as f32);
            uv[h][v as usize] = Vec2::new(col / WIDTH as f32, row / HEIGHT as f32);
        }
    }
    Ok(UvAtlas {
        topology: topo.kind,
        uv,
        face_half: label,
    })
}

fn body_atlas(model: &BodyModel, topo: &Topology) -> Result<UvAtlas, AtlasError> {
    let l = Landmarks::new(model, &model.joints(&[]))?;
    let label = body_labels(model, topo, &l);
    // Seen from the front the body's left (+x) is on the right; the back is seen from behind.
    // Landmarks are [left, right].
    let (ankle, wrist) = (l.ankle, l.wrist);
    layout(topo, label, |h, c| {
        let at = |p: Vec3| rim_middle(c, &topo.rest, p);
        let [a, b] = if h == 0 { [1, 0] } else { [0, 1] };
        Some([at(ankle[a])?, at(ankle[b])?, at(wrist[b])?, at(wrist[a])?])
    })
}

fn skirt_atlas(topo: &Topology) -> Result<UvAtlas, AtlasError> {
    // Faces of segment j span angles j..j+1; front when that span is within −90°..90°. The seams run down
    // the sides at segments q (+x, the body's left) and 3q (−x).
    let q = SEGMENTS / 4;
    let mut label = vec![0u8; topo.faces.len()];
    for i in 0..RINGS - 1 {
        for j in 0..SEGMENTS {
            let front = !(q..3 * q).contains(&j);
            for t in 0..2 {
                label[(i * SEGMENTS + j) * 2 + t] = if front { 0 } else { 1 };
            }
        }
    }
    let (top, bottom) = (0, RINGS - 1);
    layout(topo, label, |h, _| {
        // The seam on the viewer's left and right: the front is seen from the front, the back from behind.
        let (vl, vr) = if h == 0 { (3 * q, q) } else { (q, 3 * q) };
        Some([
            skirt::vertex(bottom, vl),
            skirt::vertex(bottom, vr),
            skirt::vertex(top, vr),
            skirt::vertex(top, vl),
        ])
    })
}

/// Magic of the atlas file (`samples/atlas/*.uvatlas`): little-endian, then `u32` topology (0 body,
/// 1 skirt), `u32` V, `u32` F, `f32` [2, V, 2] UVs (front then back, NaN = none), `u8` [F] face halves.
pub const ATLAS_MAGIC: &[u8; 8] = b"DRAPEUV1";

impl UvAtlas {
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = ATLAS_MAGIC.to_vec();
        let t: u32 = match self.topology {
            TopologyKind::Body => 0,
            TopologyKind::Skirt => 1,
        };
        for x in [t, self.uv[0].len() as u32, self.face_half.len() as u32] {
            b.extend(x.to_le_bytes());
        }
        for half in &self.uv {
            for p in half {
                b.extend(p.x.to_le_bytes());
                b.extend(p.y.to_le_bytes());
            }
        }
        b.extend(&self.face_half);
        b
    }

    /// Parse [`UvAtlas::to_bytes`]; `None` if the bytes are not an atlas.
    pub fn from_bytes(b: &[u8]) -> Option<UvAtlas> {
        let u32_at = |o: usize| b.get(o..o + 4).map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]));
        if b.get(..8)? != ATLAS_MAGIC {
            return None;
        }
        let topology = match u32_at(8)? {
            0 => TopologyKind::Body,
            1 => TopologyKind::Skirt,
            _ => return None,
        };
        let (v, f) = (u32_at(12)? as usize, u32_at(16)? as usize);
        if b.len() != 20 + v * 16 + f {
            return None;
        }
        let f32_at = |o: usize| f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        let half = |h: usize| {
            (0..v)
                .map(|i| Vec2::new(f32_at(20 + (h * v + i) * 8), f32_at(24 + (h * v + i) * 8)))
                .collect()
        };
        Some(UvAtlas {
            topology,
            uv: [half(0), half(1)],
            face_half: b[20 + v * 16..].to_vec(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixels_on_shared_edges_and_vertices_go_to_one_face() {
        // A 6 × 6 grid of squares with corners on pixel centres, split both ways and in both
        // orientations: every centre inside the grid is visited exactly once, the ones on its outer
        // border at most once.
        for flip in [false, true] {
            let mut count = vec![0u32; 16 * 16];
            let c = |i: usize, j: usize| Vec2::new(2.5 + i as f32 * 2.0, 2.5 + j as f32 * 2.0);
            for i in 0..6 {
                for j in 0..6 {
                    let q = [c(i, j), c(i + 1, j), c(i + 1, j + 1), c(i, j + 1)];
                    let tris = if (i + j) % 2 == 0 {
                        [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
                    } else {
                        [[q[0], q[1], q[3]], [q[1], q[2], q[3]]]
                    };
                    for mut t in tris {
                        if flip {
                            t.swap(1, 2);
                        }
                        for_each_pixel(t, |x, y, w| {
                            assert!(w.iter().all(|w| (-1e-6..=1.0 + 1e-6).contains(w)));
                            count[y * 16 + x] += 1;
                        });
                    }
                }
            }
            for y in 2..15 {
                for x in 2..15 {
                    let inner = (3..14).contains(&x) && (3..14).contains(&y);
                    let n = count[y * 16 + x];
                    assert!(if inner { n == 1 } else { n <= 1 }, "({x}, {y}): {n}");
                }
            }
        }
    }
}
