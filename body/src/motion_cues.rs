//! Motion cues: what the body's recent motion does to the cloth, as a short vector per frame.
//!
//! Canonical space (`canonical`) removes the root's rotation and translation, so the pyramid's
//! conditions (the posed body, its normals) say nothing about which way is down, how fast the body
//! turns or how hard it accelerates; yet a garment hangs along the effective gravity it feels in the
//! body's frame (g − a: none in the flight of a jump, sideways in a spin's turn) and lags behind its
//! recent swings. These cues carry that, beyond the paper's single-frame conditions (notes/
//! training.md, session 16: on our data a kernel map from the body image loses 7-13 % of its
//! validation error on the bottoms with them, mostly from the lagged effective gravity).
//!
//! Per frame, [`CUES`] numbers, all in the root's frame (the canonical frame), dimensionless:
//! for each lag in [`LAGS_S`]: the effective gravity `R₀⁻¹ (g − a)` / 9.81 (3), the root's angular
//! velocity / 2π (3, turns per second); then the root's linear velocity / 2 m/s (3): 33 numbers.
//! Lags and steps are in seconds, so a clip's frame rate does not change what they mean. Causal (frames
//! at and before `f` only, a streaming stage can compute them) and deterministic; frames before the
//! first are the first (the body is taken as at rest before the clip starts).

use glam::{Quat, Vec3};

use crate::skin::BodyPose;

/// Lags of the gravity and spin cues, seconds: the cloth still swings from what the body did half a
/// second and more ago (scripts/motion_cue_probe.py: lags to 0.75 s explain 7-13 % of the bottoms'
/// validation error beyond the body image, lags to 0.25 s 3-7 %).
pub const LAGS_S: [f64; 5] = [0.0, 0.1, 0.25, 0.5, 0.75];
const _: () = assert!(LAGS_S[0] == 0.0, "the velocity cue is taken at the first lag");
/// Numbers per frame: 6 per lag and the velocity.
pub const CUES: usize = 6 * LAGS_S.len() + 3;
/// The definition's version: raised whenever what the numbers mean changes (lags, step, scaling),
/// since a change that keeps [`CUES`] would otherwise pass unseen. Training sets record it (their
/// cues are remade when it differs) and models trained on them too (one of another version is
/// refused: it would read numbers that mean something else).
pub const CUES_VERSION: u32 = 1;
/// Finite-difference step, seconds (4 frames at 60 fps, 2 at 30): one frame of motion capture makes
/// accelerations noisy, and the cloth responds to forces over tens of milliseconds anyway.
const STEP_S: f64 = 1.0 / 15.0;
/// Standard gravity, m/s², along −Y (the simulator's and the body's up is +Y).
pub const GRAVITY: Vec3 = Vec3::new(0.0, -9.81, 0.0);

/// The root's world rotation and position (`BodyPose::rotations[0]`, and `trans`: the root joint
/// sits at its rest place plus `trans`, so differences of `trans` are the root's motion).
fn root(pose: &BodyPose) -> (Quat, Vec3) {
    (pose.rotations[0], pose.trans)
}

/// The cues of frame `f` of a motion at `fps` frames per second; `pose_at(k)` is the body pose of
/// frame `k` (called for a few frames at and before `f`).
pub fn motion_cues(pose_at: impl Fn(usize) -> BodyPose, f: usize, fps: f64) -> [f32; CUES] {
    let frames = |s: f64| (s * fps).round() as usize;
    let k = frames(STEP_S).max(1);
    let dt = (k as f64 / fps) as f32;
    let at = |back: usize| root(&pose_at(f.saturating_sub(back)));
    // Velocity (world m/s) and angular velocity (rad/s, in the earlier root frame) over one step,
    // from the roots at its end and its start.
    let velocity = |(r1, p1): (Quat, Vec3), (r0, p0): (Quat, Vec3)| {
        let v = (p1 - p0) / dt;
        // The turn on the short way round (q and −q are one rotation).
        let d = r0.inverse() * r1;
        let (axis, angle) = if d.w < 0.0 { -d } else { d }.to_axis_angle();
        let w = if angle.is_finite() {
            axis * angle / dt
        } else {
            Vec3::ZERO
        };
        (v, w)
    };
    let mut out = [0.0f32; CUES];
    for (i, &lag) in LAGS_S.iter().enumerate() {
        let back = frames(lag);
        // Three roots a step apart: each pose is evaluated once (a frame's cues take 15).
        let (now, before, earlier) = (at(back), at(back + k), at(back + 2 * k));
        let (v1, w) = velocity(now, before);
        let (v0, _) = velocity(before, earlier);
        let a = (v1 - v0) / dt; // world m/s²
        let r = now.0;
        let g = r.inverse() * (GRAVITY - a) / 9.81;
        let w = w / std::f32::consts::TAU;
        out[6 * i..6 * i + 3].copy_from_slice(&g.to_array());
        out[6 * i + 3..6 * i + 6].copy_from_slice(&w.to_array());
        if i == 0 {
            // The velocity now (the first lag is 0: checked below at compile time).
            out[CUES - 3..].copy_from_slice(&(r.inverse() * v1 / 2.0).to_array());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const FPS: f64 = 60.0;

    fn pose(rotation: Quat, trans: Vec3) -> BodyPose {
        let mut p = BodyPose::rest(3);
        p.rotations[0] = rotation;
        p.trans = trans;
        p
    }

    fn close(a: &[f32], b: &[f32], tol: f32) {
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!((x - y).abs() < tol, "cue {i}: {x} against {y} (all {a:?})");
        }
    }

    #[test]
    fn a_body_at_rest_feels_gravity_in_its_own_frame() {
        // Lying down (turned −90° about X) and still: every lag feels plain gravity, in the root's
        // frame (along its −Z, not its −Y), and the spin and velocity are zero.
        let r = Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
        let c = motion_cues(|_| pose(r, Vec3::new(0.3, 0.9, -1.0)), 40, FPS);
        let down = (r.inverse() * Vec3::NEG_Y).to_array();
        for i in 0..LAGS_S.len() {
            close(&c[6 * i..6 * i + 3], &down, 1e-5);
            close(&c[6 * i + 3..6 * i + 6], &[0.0; 3], 1e-6);
        }
        close(&c[CUES - 3..], &[0.0; 3], 1e-6);
        assert!(
            (down[2] + 1.0).abs() < 1e-6,
            "the test's premise: down is the root's −Z"
        );
    }

    #[test]
    fn free_fall_cancels_gravity_and_uniform_acceleration_adds_to_it() {
        // trans = ½ g t²: the effective gravity is zero (a quadratic is differenced exactly).
        let fall = |f: usize| {
            let t = f as f32 / FPS as f32;
            pose(Quat::IDENTITY, 0.5 * GRAVITY * t * t)
        };
        let c = motion_cues(fall, 60, FPS);
        for i in 0..LAGS_S.len() {
            close(&c[6 * i..6 * i + 3], &[0.0; 3], 1e-3);
        }
        // Falling for a second at the lag-0 frame: the velocity is g·t (less half a step, the
        // backward difference's centre: 2 frames), in units of 2 m/s.
        let t = 1.0 - 2.0 / 60.0;
        close(&c[CUES - 3..], &[0.0, -9.81 * t / 2.0, 0.0], 2e-3);
        // Accelerating along world +Z at 4.905 m/s² while turned 90° about Y: the cloth feels g and
        // half of g backwards, which is along the root's +X.
        let r = Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
        let push = |f: usize| {
            let t = f as f32 / FPS as f32;
            pose(r, Vec3::new(0.0, 0.0, 0.5 * 4.905 * t * t))
        };
        let c = motion_cues(push, 60, FPS);
        let want = (r.inverse() * (GRAVITY - Vec3::new(0.0, 0.0, 4.905)) / 9.81).to_array();
        close(&c[0..3], &want, 1e-3);
        assert!(
            (want[0] - 0.5).abs() < 1e-5,
            "premise: world −Z is the root's +X, {want:?}"
        );
    }

    #[test]
    fn a_steady_spin_reads_as_turns_per_second_about_the_root_axis() {
        // Half a turn per second about world Y, the root tilted 90° about X first (so world Y is
        // not the root's Y): the cue is the spin axis in the root frame times 0.5 turns/s.
        let tilt = Quat::from_rotation_x(std::f32::consts::FRAC_PI_2);
        let spin = |f: usize| {
            let t = f as f32 / FPS as f32;
            pose(Quat::from_rotation_y(std::f32::consts::PI * t) * tilt, Vec3::ZERO)
        };
        let c = motion_cues(spin, 90, FPS);
        let axis = (tilt.inverse() * Vec3::Y * 0.5).to_array();
        for i in 0..LAGS_S.len() {
            close(&c[6 * i + 3..6 * i + 6], &axis, 1e-4);
        }
        assert!(
            (axis[2] + 0.5).abs() < 1e-5,
            "premise: world Y is the root's −Z, {axis:?}"
        );
    }

    #[test]
    fn the_cues_are_causal_and_lag_by_their_stated_times() {
        // A step in acceleration at frame 100: frame 108's lag-0 cue sees it, its 0.25 s cue (15
        // frames back) does not; later frames never change an earlier frame's cues.
        let jerk = |f: usize| {
            let t = f.saturating_sub(100) as f32 / FPS as f32;
            pose(Quat::IDENTITY, Vec3::new(0.5 * 9.81 * t * t, 0.0, 0.0))
        };
        let c = motion_cues(jerk, 108, FPS);
        assert!(c[0] < -0.5, "lag 0 feels the push backwards: {:?}", &c[0..3]);
        assert_eq!(LAGS_S[2], 0.25);
        close(&c[12..15], &[0.0, -1.0, 0.0], 1e-6);
        let rest = |f: usize| {
            if f <= 108 {
                jerk(f)
            } else {
                pose(Quat::IDENTITY, Vec3::splat(9.0))
            }
        };
        assert_eq!(motion_cues(rest, 108, FPS), c);
    }
}
