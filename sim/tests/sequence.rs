//! Sequences on the default body against independent references: a point-in-mesh test by ray parity
//! (not the simulator's closest-point signed distance), edge strain recomputed from the template's
//! faces, and the shared clips with every fabric.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use drape_body::default_body::default_body;
use drape_body::garment::{GarmentKind, GarmentParams, Topology, TopologyKind, skirt::skirt_topology, template};
use drape_body::{BodyModel, BodyPose};
use drape_formats::motion::read_motion;
use drape_sim::sequence::top_boundary_loop;
use drape_sim::{Fabric, GarmentSim, MotionFrames, SequenceConfig};
use glam::{Quat, Vec3};

fn motion_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../samples/motions/humanoid3d_{name}.txt"))
}

fn garment(model: &BodyModel, kind: GarmentKind) -> (Topology, drape_body::garment::Garment) {
    let topo = match kind.topology() {
        TopologyKind::Body => Topology::body(model),
        TopologyKind::Skirt => skirt_topology(model).unwrap(),
    };
    let g = template::make(model, &topo, kind, &GarmentParams::default_for(kind), &[]).unwrap();
    (topo, g)
}

/// `fabric` on the default body over `frames` of `motion`, default settings.
fn simulate<'m>(
    model: &Arc<BodyModel>,
    (topo, g): (&Topology, &drape_body::garment::Garment),
    fabric: &Fabric,
    motion: &'m drape_formats::motion::Motion,
    frames: std::ops::Range<usize>,
) -> MotionFrames<'m> {
    MotionFrames::new(
        model.clone(),
        topo,
        g,
        &[],
        fabric,
        motion,
        frames,
        SequenceConfig::default(),
    )
    .unwrap()
}

/// Möller–Trumbore: does the ray from `o` along `d` cross triangle (a, b, c) at t > 0?
fn ray_hits(o: Vec3, d: Vec3, a: Vec3, b: Vec3, c: Vec3) -> bool {
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-12 {
        return false;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    e2.dot(q) * inv > 0.0
}

/// Share of `points` inside the closed-ish body mesh, percent: a point is inside when most of three
/// skewed rays cross the surface an odd number of times (the vote absorbs rays through small holes
/// and grazing hits). Brute force over all triangles: slow and simple on purpose.
fn inside_percent_by_parity(points: &[Vec3], body: &[Vec3], faces: &[[u32; 3]]) -> f32 {
    let dirs = [
        Vec3::new(0.31, 0.93, 0.17).normalize(),
        Vec3::new(-0.72, 0.11, 0.68).normalize(),
        Vec3::new(0.05, -0.61, -0.79).normalize(),
    ];
    // Bounding box cull: a point outside the body's box is outside.
    let (lo, hi) = body
        .iter()
        .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(l, h), p| {
            (l.min(*p), h.max(*p))
        });
    let inside = points
        .iter()
        .filter(|&&p| {
            if p.cmplt(lo).any() || p.cmpgt(hi).any() {
                return false;
            }
            let votes = dirs
                .iter()
                .filter(|&&d| {
                    let n = faces
                        .iter()
                        .filter(|f| ray_hits(p, d, body[f[0] as usize], body[f[1] as usize], body[f[2] as usize]))
                        .count();
                    n % 2 == 1
                })
                .count();
            votes >= 2
        })
        .count();
    100.0 * inside as f32 / points.len() as f32
}

/// (mean, max) |l − l₀| / l₀ over every face edge (each interior edge counted twice, which weights the
/// mean the same way as counting once: every interior edge appears exactly twice).
fn strain_by_faces(points: &[Vec3], rest: &[Vec3], faces: &[[u32; 3]]) -> (f32, f32) {
    let (mut sum, mut n, mut max) = (0.0f64, 0usize, 0.0f32);
    for f in faces {
        for k in 0..3 {
            let (a, b) = (f[k] as usize, f[(k + 1) % 3] as usize);
            let l0 = rest[a].distance(rest[b]);
            let s = (points[a].distance(points[b]) - l0).abs() / l0;
            sum += s as f64;
            n += 1;
            max = max.max(s);
        }
    }
    ((sum / n as f64) as f32, max)
}

#[test]
fn every_garment_on_the_walk_stays_outside_the_body_and_barely_stretches() {
    // The goals on every built-in garment: under 1 % of the vertices inside the body in every
    // checked frame, mean edge strain under 3 % over the sequence (a single frame of the shorts reaches
    // 3.1 % at mid-stride), checked by the independent references (ray parity over the whole body: slow)
    // at frames 0 and 12 of the first 24.
    let model = Arc::new(default_body().unwrap());
    let motion = read_motion(&motion_path("walk")).unwrap();
    for kind in drape_body::garment::template::KINDS {
        let (topo, g) = garment(&model, kind);
        let frames = simulate(&model, (&topo, &g), &Fabric::cotton(), &motion, 0..24);
        let name = kind.name();
        let (mut checked, mut strain_sum, mut count) = (0, 0.0f32, 0);
        for f in frames {
            let f = f.unwrap();
            assert_eq!(
                f.garment.len(),
                g.num_vertices(),
                "{name}: frames keep the template's vertex count"
            );
            assert!(f.garment.iter().all(|p| p.is_finite()), "{name} frame {}", f.index);
            strain_sum += f.quality.mean_strain;
            count += 1;
            if f.index % 12 != 0 {
                continue;
            }
            checked += 1;
            let inside = inside_percent_by_parity(&f.garment, &f.body, &model.faces);
            let (mean, max) = strain_by_faces(&f.garment, &g.rest, &g.faces);
            eprintln!(
                "{name} frame {}: inside {inside:.3}% (simulator says {:.3}%), strain mean {mean:.4} max {max:.3} \
                 (simulator {:.4} / {:.3}; glued to the skin {:.4})",
                f.index, f.quality.inside_percent, f.quality.mean_strain, f.quality.max_strain, f.quality.glued_strain
            );
            assert!(inside < 1.0, "{name} frame {}: {inside}% is inside the body", f.index);
            // Less than the skin itself stretches under it: the cloth takes up the body's deformation by
            // sliding and folding, as a garment does, instead of following the skin.
            assert!(
                mean < f.quality.glued_strain,
                "{name} frame {}: strain {mean} vs the skin-glued template's {}",
                f.index,
                f.quality.glued_strain
            );
            // The simulator's own figures agree with the independent ones.
            assert!((f.quality.mean_strain - mean).abs() < 1e-3, "{name}");
            assert!((f.quality.max_strain - max).abs() < 1e-3, "{name}");
            assert!((f.quality.inside_percent - inside).abs() < 0.5, "{name}");
        }
        assert_eq!(checked, 2);
        let sequence_mean = strain_sum / count as f32;
        eprintln!("{name}: mean edge strain {sequence_mean:.4} over {count} frames");
        assert!(
            sequence_mean < 0.03,
            "{name}: mean edge strain {sequence_mean} over the sequence"
        );
    }
}

#[test]
fn frames_do_not_depend_on_the_thread_count() {
    let model = Arc::new(default_body().unwrap());
    let (topo, g) = garment(&model, GarmentKind::TShirt);
    let motion = read_motion(&motion_path("spin")).unwrap();
    let run = |threads: usize| {
        let mut frames = simulate(&model, (&topo, &g), &Fabric::silk(), &motion, 0..4);
        frames.set_threads(threads).unwrap();
        frames.map(|f| f.unwrap()).collect::<Vec<_>>()
    };
    let (one, three) = (run(1), run(3));
    assert_eq!(one.len(), 4);
    for (a, b) in one.iter().zip(&three) {
        // Bit for bit: the parts touch disjoint vertices, and each vertex's collision is its own.
        assert_eq!(a.garment, b.garment, "frame {}", a.index);
        assert_eq!(a.stats.queries, b.stats.queries);
        assert_eq!(a.stats.contacts, b.stats.contacts);
        assert_eq!(a.quality.inside_percent, b.quality.inside_percent);
    }
    // The garment moved with the spin (the comparison is not of two idle meshes).
    let moved = one[3]
        .garment
        .iter()
        .zip(&one[0].garment)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    assert!(moved > 0.01, "moved {moved} m");
}

#[test]
fn the_waistband_follows_the_skinned_body_and_the_settle_ends_on_frame_zero() {
    let model = Arc::new(default_body().unwrap());
    let (topo, g) = garment(&model, GarmentKind::Skirt);
    let config = SequenceConfig::default();
    let mut sim = GarmentSim::new(model.clone(), &topo, &g, &[], &Fabric::denim(), 30.0, config).unwrap();
    // The carried vertices are the top loop: every one at least as high as any other boundary vertex
    // of its loop's neighbourhood; here, simply above the skirt's mean height.
    let band = sim.carried().to_vec();
    assert_eq!(band, top_boundary_loop(&g.rest, &g.faces));
    assert!(!band.is_empty());
    let mean_y = g.rest.iter().map(|p| p.y).sum::<f32>() / g.rest.len() as f32;
    assert!(band.iter().all(|&i| g.rest[i as usize].y > mean_y));
    // A pose: hips turned 30° about Y and lifted, one thigh forward.
    let mut pose = BodyPose::rest(model.num_joints());
    pose.rotations[0] = Quat::from_rotation_y(0.5);
    pose.trans = Vec3::new(0.3, 0.05, -0.2);
    if let Some(j) = model.joint("LeftUpLeg") {
        pose.rotations[j] = Quat::from_rotation_x(-0.4);
    }
    let f = sim.advance(&pose).unwrap();
    // Reference: the body posed directly, and the band skinned the way the body is (rigid root
    // transform about the rest root joint, since these vertices hang on the hips).
    let body = model.pose(&[], &pose);
    let max_body = f
        .body
        .iter()
        .zip(&body.vertices)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    assert!(
        max_body < 1e-5,
        "the settle must end exactly on the first frame's pose: {max_body} m off"
    );
    let skinned =
        drape_body::unpose::GarmentFrame::new(&model, &topo.binding.subset(&g.vertices), &[], &pose).skin(&g.rest);
    for &i in &band {
        let d = f.garment[i as usize].distance(skinned[i as usize]);
        assert!(d < 1e-4, "band vertex {i} is {d} m from its skinned place");
    }
    // And the skirt hangs below its waistband: nothing rose above it.
    let top = band.iter().map(|&i| f.garment[i as usize].y).fold(f32::MIN, f32::max);
    assert!(f.garment.iter().all(|p| p.y <= top + 0.01));
}

/// The fastest `count` frames of a clip: where the root moves most.
fn fastest_frames(motion: &drape_formats::motion::Motion, count: usize) -> std::ops::Range<usize> {
    let n = motion.frames();
    let speed = |f: usize| motion.root_translation[(f + 1).min(n - 1)].distance(motion.root_translation[f]);
    let start = (0..n.saturating_sub(count))
        .max_by(|&a, &b| speed(a).total_cmp(&speed(b)))
        .unwrap_or(0);
    start..(start + count).min(n)
}

/// No NaN and no explosion in frame `f` of garment `g`; returns its mean edge strain (from the faces).
///
/// No explosion: no vertex farther outside the body's box than half the garment's own size (the
/// half-diagonal of its rest box: a garment held by the body cannot swing farther out without tearing;
/// a loose t-shirt's hem flies 19 cm out in the backflip, silk shorts' legs 17 cm), the mean strain
/// bounded and no edge more than 5 cm too long. A blown-up solve stretches edges by metres and the mean strain past 100 %; 25 %
/// sits well above what the clips reach (the shorts' backflip: 13-15 %, a value that moves by ±1.5 % with
/// any float-level change of the chaotic dynamics, so a bound at 15 % failed at random). Relative max
/// strain is no test of explosion: 2 mm edges pinched at the crotch reach 900 %. The shorts' 6-15 % mean
/// strain on fast clips is far above the 3 % goal the walk holds: forced by the skin, see
/// notes/sim-perf.md.
fn assert_no_explosion(label: &str, f: &drape_sim::SimFrame, g: &drape_body::garment::Garment) -> f32 {
    assert!(f.garment.iter().all(|p| p.is_finite()), "{label} frame {}", f.index);
    let (lo, hi) = f
        .body
        .iter()
        .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(l, h), p| {
            (l.min(*p), h.max(*p))
        });
    let (rlo, rhi) = g
        .rest
        .iter()
        .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(l, h), p| {
            (l.min(*p), h.max(*p))
        });
    let m = Vec3::splat(0.5 * rlo.distance(rhi));
    assert!(
        f.garment.iter().all(|p| p.cmpge(lo - m).all() && p.cmple(hi + m).all()),
        "{label} frame {}: the garment left the body: a vertex {:.3} m outside its box (bound {:.3} m)",
        f.index,
        f.garment
            .iter()
            .map(|p| (lo - *p).max(*p - hi).max_element())
            .fold(f32::MIN, f32::max),
        m.x
    );
    let (mean, max) = strain_by_faces(&f.garment, &g.rest, &g.faces);
    let longest = g
        .faces
        .iter()
        .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
        .map(|(a, b)| {
            let (a, b) = (a as usize, b as usize);
            f.garment[a].distance(f.garment[b]) - g.rest[a].distance(g.rest[b])
        })
        .fold(0.0f32, f32::max);
    assert!(
        longest < 0.05 && mean < 0.25,
        "{label} frame {}: strain mean {mean}, max {max}, an edge {longest} m too long",
        f.index
    );
    mean
}

#[test]
fn every_garment_on_every_clip_stays_finite_and_on_the_body() {
    // The shorts run every fabric below; the other garments run cotton through each clip's 4 fastest
    // frames, from 8 frames before them: a settle that blends from the rest pose straight into the
    // middle of a backflip's tuck drags the legs out of the trousers, a start no data set makes.
    let model = Arc::new(default_body().unwrap());
    for kind in drape_body::garment::template::KINDS {
        if kind == GarmentKind::Shorts {
            continue;
        }
        let (topo, g) = garment(&model, kind);
        for clip in ["walk", "run", "kick", "spin", "jump", "backflip"] {
            let motion = read_motion(&motion_path(clip)).unwrap();
            let label = format!("{}/{clip}", kind.name());
            let fast = fastest_frames(&motion, 4);
            let mut frames = simulate(
                &model,
                (&topo, &g),
                &Fabric::cotton(),
                &motion,
                fast.start.saturating_sub(8)..fast.end,
            );
            frames.set_threads(2).unwrap();
            let mut worst_inside = 0.0f32;
            for f in frames {
                let f = f.unwrap_or_else(|e| panic!("{label}: {e}"));
                assert_no_explosion(&label, &f, &g);
                worst_inside = worst_inside.max(f.quality.inside_percent);
            }
            eprintln!("{label}: worst inside {worst_inside:.3}%");
            // Measured (session 16): 0-1.7 % in the worst frame of any garment and clip (trousers in
            // the backflip's tuck); with body collision off, 15-61 %.
            assert!(
                worst_inside < 3.0,
                "{label}: {worst_inside:.3}% of the vertices inside the body in a frame"
            );
        }
    }
}

#[test]
fn every_clip_with_every_fabric_stays_finite_and_on_the_body() {
    let model = Arc::new(default_body().unwrap());
    let (topo, g) = garment(&model, GarmentKind::Shorts);
    for clip in ["walk", "run", "kick", "spin", "jump", "backflip"] {
        let motion = read_motion(&motion_path(clip)).unwrap();
        let frames = fastest_frames(&motion, 12);
        for fabric in Fabric::presets() {
            let frames = simulate(&model, (&topo, &g), &fabric, &motion, frames.clone());
            let (mut worst_inside, mut worst_mean) = (0.0f32, 0.0f32);
            let (mut strain_sum, mut glued_sum) = (0.0f32, 0.0f32);
            for f in frames {
                let f = f.unwrap_or_else(|e| panic!("{clip}/{}: {e}", fabric.name));
                let mean = assert_no_explosion(&format!("shorts/{clip}/{}", fabric.name), &f, &g);
                worst_inside = worst_inside.max(f.quality.inside_percent);
                worst_mean = worst_mean.max(mean);
                strain_sum += mean;
                glued_sum += f.quality.glued_strain;
            }
            eprintln!(
                "{clip}/{}: worst inside {worst_inside:.3}%, worst frame mean strain {:.2}%, over the frames {:.2}% \
                 (glued to the skin {:.2}%)",
                fabric.name,
                worst_mean * 100.0,
                strain_sum / 12.0 * 100.0,
                glued_sum / 12.0 * 100.0
            );
            // Measured (session 16): 0-3.8 % in the worst of the 12 fastest frames (denim in the
            // backflip); with body collision off, 15-61 %.
            assert!(
                worst_inside < 6.0,
                "shorts/{clip}/{}: {worst_inside:.3}% of the vertices inside the body in a frame",
                fabric.name
            );
            // The shorts' fast clips miss the 3 % goal because the body forces it: the skin under them
            // stretches more (linear blend skinning at the hips), and the cloth must stay below that.
            assert!(
                strain_sum < glued_sum,
                "{clip}/{}: the cloth stretches more than the skin under it ({strain_sum} vs {glued_sum} summed)",
                fabric.name
            );
        }
    }
}
