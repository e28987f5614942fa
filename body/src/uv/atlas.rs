//! The front/back UV atlas (DESIGN.md §2): H × W = 512 × 256, the front half in rows 0..256 and the back
//! half in rows 256..512, each 256 × 256. One atlas per topology, made once from the default body.
//!
//! Body topology layout. The paper warps a frontal view with thin-plate splines; here the body is first
//! spread (arms raised to 30° below horizontal, forearms straightened, legs opened) with the body's own
//! skinning so no limb hides another, then every vertex is projected orthographically onto the image
//! plane and unrolled about its limb: a point at angle φ about the limb axis (φ = 0 facing the camera)
//! moves sideways from `r sin φ` (the projection, which crushes the flanks) to `r φ` (arc length), so
//! flanks keep their width. Limbs blend by the skinning weights of their parts, which keeps the map
//! smooth across shoulders and hips. Faces face front or back by the side of their limb axis they lie
//! on; the side seams (φ = ±90°) are cut, and their vertices have a UV in both halves. The back half is
//! mirrored so it reads as the body seen from behind. Head, hands and feet are left out.
//!
//! Skirt topology layout: the tube unrolls exactly, angle across and height down, at one scale.

use glam::{Quat, Vec2, Vec3};

use crate::garment::parts::{BodyParts, Landmarks, MissingJoint};
use crate::garment::skirt::{self, RINGS, SEGMENTS};
use crate::garment::{Topology, TopologyKind};
use crate::model::BodyModel;
use crate::skin::BodyPose;

pub const HEIGHT: usize = 512;
pub const WIDTH: usize = 256;
/// Rows of one half.
pub const HALF: usize = 256;
/// Face not in the atlas.
pub const NO_HALF: u8 = u8::MAX;
/// Empty border of each half, pixels at 512 × 256.
const MARGIN: f32 = 3.0;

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
    /// Smallest and largest face area scale relative to the median (1 = equal-area).
    pub area_scale_min: f32,
    pub area_scale_max: f32,
    /// Atlas vertices with no UV in either half.
    pub vertices_without_uv: usize,
}

impl UvAtlas {
    /// The atlas of a topology.
    pub fn build(model: &BodyModel, topo: &Topology) -> Result<UvAtlas, MissingJoint> {
        match topo.kind {
            TopologyKind::Body => body_atlas(model, topo),
            TopologyKind::Skirt => Ok(skirt_atlas(topo)),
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
                aniso.push(s1 / s2.max(1e-12));
                scale.push(s1 * s2);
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
fn singular_values(a: Vec3, b: Vec3, c: Vec3, p: [Vec2; 3]) -> Option<(f32, f32)> {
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
pub fn for_each_pixel(p: [Vec2; 3], mut f: impl FnMut(usize, usize, [f32; 3])) {
    let lo = p[0].min(p[1]).min(p[2]);
    let hi = p[0].max(p[1]).max(p[2]);
    let area = (p[1] - p[0]).perp_dot(p[2] - p[0]);
    if area.abs() < 1e-12 {
        return;
    }
    for y in (lo.y - 0.5).ceil().max(0.0) as usize..=((hi.y - 0.5).floor().max(-1.0)) as usize {
        for x in (lo.x - 0.5).ceil().max(0.0) as usize..=((hi.x - 0.5).floor().max(-1.0)) as usize {
            let c = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let w0 = (p[1] - c).perp_dot(p[2] - c) / area;
            let w1 = (p[2] - c).perp_dot(p[0] - c) / area;
            let w2 = 1.0 - w0 - w1;
            if w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0 {
                f(x, y, [w0, w1, w2]);
            }
        }
    }
}

/// Closest point on segment `a b` and the unit direction of the segment.
fn on_segment(p: Vec3, a: Vec3, b: Vec3) -> (Vec3, Vec3, f32) {
    let d = b - a;
    let t = ((p - a).dot(d) / d.length_squared().max(1e-12)).clamp(0.0, 1.0);
    let c = a + d * t;
    (c, d.normalize_or_zero(), p.distance(c))
}

fn body_atlas(model: &BodyModel, topo: &Topology) -> Result<UvAtlas, MissingJoint> {
    let bp = BodyParts::new(model);
    let joints = model.joints(&[]);
    let l = Landmarks::new(model, &joints)?;
    // 1. Spread the body so limbs do not overlap in a frontal view.
    let mut pose = BodyPose::rest(model.num_joints());
    let set = |pose: &mut BodyPose, name: &str, parent_world: Quat, from: Vec3, to: Vec3| -> Quat {
        let world = Quat::from_rotation_arc(from.normalize(), to.normalize());
        if let Some(j) = model.joint(name) {
            pose.rotations[j] = parent_world.inverse() * world;
        }
        world
    };
    for (s, sign) in [(0usize, 1f32), (1, -1.0)] {
        let arm = Vec3::new(sign * 30f32.to_radians().cos(), -30f32.to_radians().sin(), 0.0);
        let (up, fore) = if s == 0 {
            ("LeftArm", "LeftForeArm")
        } else {
            ("RightArm", "RightForeArm")
        };
        let r = set(&mut pose, up, Quat::IDENTITY, l.elbow[s] - l.shoulder[s], arm);
        set(&mut pose, fore, r, l.wrist[s] - l.elbow[s], arm);
        let leg = Vec3::new(sign * 14f32.to_radians().sin(), -14f32.to_radians().cos(), 0.0);
        let lname = if s == 0 { "LeftUpLeg" } else { "RightUpLeg" };
        let r = set(&mut pose, lname, Quat::IDENTITY, l.knee[s] - l.hip[s], leg);
        set(
            &mut pose,
            if s == 0 { "LeftLeg" } else { "RightLeg" },
            r,
            l.ankle[s] - l.knee[s],
            leg,
        );
    }
    let posed = model.pose(&[], &pose);
    let pj = |name: &str| model.joint(name).map(|j| posed.joints[j]);
    let lp = Landmarks {
        hips: l.hips,
        neck: l.neck,
        shoulder: [
            pj("LeftArm").unwrap_or(l.shoulder[0]),
            pj("RightArm").unwrap_or(l.shoulder[1]),
        ],
        elbow: [
            pj("LeftForeArm").unwrap_or(l.elbow[0]),
            pj("RightForeArm").unwrap_or(l.elbow[1]),
        ],
        wrist: [
            pj("LeftHand").unwrap_or(l.wrist[0]),
            pj("RightHand").unwrap_or(l.wrist[1]),
        ],
        hip: [
            pj("LeftUpLeg").unwrap_or(l.hip[0]),
            pj("RightUpLeg").unwrap_or(l.hip[1]),
        ],
        knee: [pj("LeftLeg").unwrap_or(l.knee[0]), pj("RightLeg").unwrap_or(l.knee[1])],
        ankle: [
            pj("LeftFoot").unwrap_or(l.ankle[0]),
            pj("RightFoot").unwrap_or(l.ankle[1]),
        ],
    };
    // Torso axis depth: the spine's z, interpolated by height between hips and neck.
    let spine_z = |y: f32| {
        let t = ((y - lp.hips.y) / (lp.neck.y - lp.hips.y)).clamp(0.0, 1.0);
        lp.hips.z + (lp.neck.z - lp.hips.z) * t
    };
    // 2. Per-bone weights (torso, upper arms, forearms, thighs, shins), smoothed over the mesh so the
    //    blend of the bones' unrollings is smooth across shoulders, elbows, hips and knees.
    let nv = topo.rest.len();
    let bones: [&[&str]; 9] = [
        &[],
        &["LeftArm", "left_shoulder"],
        &["RightArm", "right_shoulder"],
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
    let _ = &bp;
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
    // 3. Per vertex: image-plane position (x, y) after unrolling, and the side (+ front, − back).
    //    Each half unrolls with its own angle (from the front, from the back), so a face that crosses
    //    the side seam a little still opens up instead of folding back on itself.
    let mut plane = [vec![Vec2::ZERO; nv], vec![Vec2::ZERO; nv]];
    let mut side = vec![0f32; nv];
    for v in 0..nv {
        let p = posed.vertices[v];
        let mut corr = [Vec2::ZERO; 2];
        let mut dz_sum = 0.0;
        for (k, wk) in w[v].iter().enumerate() {
            if *wk <= 1e-4 {
                continue;
            }
            let s = (k + 1) % 2;
            let (c, axis, _) = match k {
                0 => (Vec3::new(0.0, p.y, spine_z(p.y)), Vec3::Y, 0.0),
                1 | 2 => on_segment(p, lp.shoulder[s], lp.elbow[s]),
                3 | 4 => on_segment(p, lp.elbow[s], lp.wrist[s]),
                5 | 6 => on_segment(p, lp.hip[s], lp.knee[s]),
                _ => on_segment(p, lp.knee[s], lp.ankle[s]),
            };
            let zp = (Vec3::Z - axis * axis.z).normalize_or_zero();
            let lat = axis.cross(zp);
            let d = p - c;
            let (dz, dl) = (d.dot(zp), d.dot(lat));
            let r = (dz * dz + dl * dl).sqrt();
            for (h, sign) in [(0usize, 1f32), (1, -1.0)] {
                let u = r * dl.atan2(dz * sign);
                corr[h] += Vec2::new(lat.x, lat.y) * (u - dl) * *wk;
            }
            dz_sum += dz * *wk;
        }
        for h in 0..2 {
            plane[h][v] = Vec2::new(p.x, p.y) + corr[h];
        }
        side[v] = dz_sum;
    }
    // 4. Faces to halves; head, hands and feet left out.
    let face_half: Vec<u8> = topo
        .faces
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
        .collect();
    // 5. Fit both halves at one scale: front (x, y), back (−x, y).
    let (mut lo, mut hi) = (Vec2::splat(f32::MAX), Vec2::splat(f32::MIN));
    for (f, tri) in topo.faces.iter().enumerate() {
        if face_half[f] == NO_HALF {
            continue;
        }
        let flip = if face_half[f] == 0 { 1.0 } else { -1.0 };
        for &v in tri {
            let q = plane[face_half[f] as usize][v as usize];
            let q = Vec2::new(q.x * flip, q.y);
            lo = lo.min(q);
            hi = hi.max(q);
        }
    }
    let ext = hi - lo;
    let s = (HALF as f32 - 2.0 * MARGIN) / ext.x.max(ext.y);
    let off = Vec2::new((HALF as f32 - ext.x * s) * 0.5, (HALF as f32 - ext.y * s) * 0.5);
    let mut uv = [vec![Vec2::NAN; nv], vec![Vec2::NAN; nv]];
    for (f, tri) in topo.faces.iter().enumerate() {
        let half = face_half[f];
        if half == NO_HALF {
            continue;
        }
        let flip = if half == 0 { 1.0 } else { -1.0 };
        for &v in tri {
            let q = plane[half as usize][v as usize];
            let col = off.x + (q.x * flip - lo.x) * s;
            let row = off.y + (hi.y - q.y) * s + half as f32 * HALF as f32;
            uv[half as usize][v as usize] = Vec2::new(col / WIDTH as f32, row / HEIGHT as f32);
        }
    }
    untangle(&mut uv, &face_half, &topo.faces);
    // A face that still folds (none on the default body) is left out rather than overlap its neighbours.
    let mut face_half = face_half;
    for (f, tri) in topo.faces.iter().enumerate() {
        let h = face_half[f];
        if h != NO_HALF {
            let p = tri.map(|v| uv[h as usize][v as usize]);
            if -(p[1] - p[0]).perp_dot(p[2] - p[0]) <= 0.0 {
                face_half[f] = NO_HALF;
            }
        }
    }
    Ok(UvAtlas {
        topology: TopologyKind::Body,
        uv,
        face_half,
    })
}

/// Remove folds (faces facing along their limb axis, at the crotch and the shoulder tops, can flip):
/// vertices of flipped faces move halfway to the mean of their neighbours in the same half, a damped
/// local Tutte relaxation, until no face of either half is flipped.
fn untangle(uv: &mut [Vec<Vec2>; 2], face_half: &[u8], faces: &[[u32; 3]]) {
    let nv = uv[0].len();
    for half in 0..2u8 {
        let hf: Vec<[u32; 3]> = faces
            .iter()
            .zip(face_half)
            .filter(|(_, h)| **h == half)
            .map(|(f, _)| *f)
            .collect();
        let mut nbr: Vec<Vec<u32>> = vec![Vec::new(); nv];
        for f in &hf {
            for k in 0..3 {
                nbr[f[k] as usize].push(f[(k + 1) % 3]);
                nbr[f[k] as usize].push(f[(k + 2) % 3]);
            }
        }
        let uvh = &mut uv[half as usize];
        for it in 0..600 {
            let flipped: Vec<&[u32; 3]> = hf
                .iter()
                .filter(|f| {
                    -(uvh[f[1] as usize] - uvh[f[0] as usize]).perp_dot(uvh[f[2] as usize] - uvh[f[0] as usize]) <= 0.0
                })
                .collect();
            if flipped.is_empty() {
                break;
            }
            let mut moving = vec![false; nv];
            for f in flipped {
                for &v in f {
                    moving[v as usize] = true;
                    // Stubborn folds: relax the whole 1-ring too.
                    if it >= 200 {
                        nbr[v as usize].iter().for_each(|&u| moving[u as usize] = true);
                    }
                }
            }
            for v in 0..nv {
                if moving[v] && !nbr[v].is_empty() {
                    let mean = nbr[v].iter().map(|&u| uvh[u as usize]).sum::<Vec2>() / nbr[v].len() as f32;
                    uvh[v] = uvh[v] * 0.5 + mean * 0.5;
                }
            }
        }
    }
}

fn skirt_atlas(topo: &Topology) -> UvAtlas {
    // Arc length across (at the mean radius), height down, one scale fitting the taller extent.
    let top = topo.rest[0].y;
    let bottom = topo.rest[topo.rest.len() - 1].y;
    let mean_r = {
        let mut s = 0.0;
        for i in 0..RINGS {
            let c: Vec3 = (0..SEGMENTS)
                .map(|j| topo.rest[skirt::vertex(i, j) as usize])
                .sum::<Vec3>()
                / SEGMENTS as f32;
            s += (0..SEGMENTS)
                .map(|j| {
                    topo.rest[skirt::vertex(i, j) as usize].distance(Vec3::new(
                        c.x,
                        topo.rest[skirt::vertex(i, j) as usize].y,
                        c.z,
                    ))
                })
                .sum::<f32>()
                / SEGMENTS as f32;
        }
        s / RINGS as f32
    };
    let width_m = mean_r * std::f32::consts::PI;
    let s = (HALF as f32 - 2.0 * MARGIN) / width_m.max(top - bottom);
    let nv = topo.rest.len();
    let mut uv = [vec![Vec2::NAN; nv], vec![Vec2::NAN; nv]];
    let q = SEGMENTS / 4;
    let mut face_half = vec![0u8; topo.faces.len()];
    for i in 0..RINGS - 1 {
        for j in 0..SEGMENTS {
            // Faces of segment j span angles j..j+1; front when that span is within −90°..90°.
            let front = !(q..3 * q).contains(&j);
            for t in 0..2 {
                face_half[(i * SEGMENTS + j) * 2 + t] = if front { 0 } else { 1 };
            }
        }
    }
    for (f, tri) in topo.faces.iter().enumerate() {
        let half = face_half[f] as usize;
        for &v in tri {
            let (i, j) = (v as usize / SEGMENTS, v as usize % SEGMENTS);
            let mut a = skirt::angle(j);
            if half == 1 {
                // Back: angle from the back centre, mirrored so the left side is on the left.
                a = if a >= 0.0 {
                    a - std::f32::consts::PI
                } else {
                    a + std::f32::consts::PI
                };
            }
            // The seam vertices at ±90° have a UV in both halves (their faces are in both).
            let col = HALF as f32 * 0.5 + a * mean_r * s;
            let y = top - (top - bottom) * i as f32 / (RINGS - 1) as f32;
            let row = (HALF as f32 - (top - bottom) * s) * 0.5 + (top - y) * s + half as f32 * HALF as f32;
            uv[half][v as usize] = Vec2::new(col / WIDTH as f32, row / HEIGHT as f32);
        }
    }
    UvAtlas {
        topology: TopologyKind::Skirt,
        uv,
        face_half,
    }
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
