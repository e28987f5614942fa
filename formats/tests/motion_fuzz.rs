//! Fuzzing every motion reader with proptest: random byte edits, number-token swaps (nan, inf,
//! huge, zero, negative) and truncations of real or realistic files. A reader may accept or reject a
//! mutated file, never panic; what it accepts is checked here, independently of the readers' own
//! `Motion::validate`, to be a motion every consumer can use (finite frame rate and positions, unit
//! quaternions, arrays of the skeleton's size, a skeleton whose parents come first), and it must
//! reject some of the cases (a reader that accepted NaN, or anything, fails). Each test prints how
//! many cases it ran.

use std::path::{Path, PathBuf};

use drape_formats::motion::{Motion, amass, bvh, cloth3d, deepmimic, gltf, mat5};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};

#[path = "motion_amass.rs"]
#[allow(dead_code)]
mod amass_file;
#[path = "motion_gltf.rs"]
#[allow(dead_code)]
mod gltf_file;

const CASES: u32 = 400;

fn sample(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../samples/motions")
        .join(name)
}

#[derive(Clone, Debug)]
enum Edit {
    Byte(usize, u8),
    /// Replace the n-th numeric token (text formats) with a nasty one.
    Token(usize, &'static str),
    Truncate(usize),
    Delete(usize, usize),
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    let nasty = prop::sample::select(vec![
        "nan",
        "inf",
        "-inf",
        "1e39",
        "0",
        "-1",
        "1e-45",
        "",
        "{",
        "]",
        "\"x\"",
        "99999999999",
    ]);
    prop::collection::vec(
        prop_oneof![
            (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Byte(i, b)),
            (any::<usize>(), nasty).prop_map(|(i, t)| Edit::Token(i, t)),
            any::<usize>().prop_map(Edit::Truncate),
            (any::<usize>(), 1usize..64).prop_map(|(i, n)| Edit::Delete(i, n)),
        ],
        1..6,
    )
}

/// Number-token swaps alone: the file stays well-formed (JSON, BVH, glTF text), so the values
/// themselves reach the reader's checks: huge numbers that overflow f32, NaN and infinity where the
/// syntax has them, zero frame times.
fn token_edits() -> impl Strategy<Value = Vec<Edit>> {
    let nasty = prop::sample::select(vec![
        "nan",
        "inf",
        "-inf",
        "1e39",
        "-1e39",
        "0",
        "-1",
        "1e-45",
        "99999999999",
    ]);
    prop::collection::vec((any::<usize>(), nasty).prop_map(|(i, t)| Edit::Token(i, t)), 1..4)
}

fn apply(seed: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut v = seed.to_vec();
    for e in edits {
        if v.is_empty() {
            break;
        }
        match e {
            Edit::Byte(i, b) => {
                let n = v.len();
                v[i % n] = *b;
            }
            Edit::Truncate(i) => v.truncate(i % v.len()),
            Edit::Delete(i, n) => {
                let s = i % v.len();
                v.drain(s..(s + n).min(v.len()));
            }
            Edit::Token(i, t) => {
                // Number tokens: maximal runs of [0-9.eE+-].
                let is_num = |c: u8| c.is_ascii_digit() || matches!(c, b'.' | b'-' | b'+' | b'e' | b'E');
                let starts: Vec<usize> = (0..v.len())
                    .filter(|&k| is_num(v[k]) && (k == 0 || !is_num(v[k - 1])))
                    .collect();
                if starts.is_empty() {
                    continue;
                }
                let s = starts[i % starts.len()];
                let e = (s..v.len()).find(|&k| !is_num(v[k])).unwrap_or(v.len());
                v.splice(s..e, t.bytes());
            }
        }
    }
    v
}

/// Why an accepted motion is not one a consumer can use, if it is not.
fn unsound(m: &Motion) -> Option<String> {
    let (f, j) = (m.root_translation.len(), m.skeleton.names.len());
    if !(m.fps.is_finite() && m.fps > 0.0) {
        return Some(format!("frame rate {}", m.fps));
    }
    if f == 0 || j == 0 || m.rotations.len() != f * j {
        return Some(format!("{f} frames, {j} joints, {} rotations", m.rotations.len()));
    }
    if let Some(t) = m.root_translation.iter().position(|t| !t.is_finite()) {
        return Some(format!("frame {t}: root translation {}", m.root_translation[t]));
    }
    if let Some(k) = m
        .rotations
        .iter()
        .position(|q| !q.is_finite() || (q.length() - 1.0).abs() > 1e-3)
    {
        return Some(format!("rotation {k}: {} is not a unit quaternion", m.rotations[k]));
    }
    if let Some(t) = &m.translations
        && (t.len() != f * j || t.iter().any(|v| !v.is_finite()))
    {
        return Some("joint translations not finite or of the wrong size".into());
    }
    let s = &m.skeleton;
    if s.parents.iter().enumerate().any(|(i, p)| p.is_some_and(|p| p >= i)) {
        return Some("a joint's parent comes after it".into());
    }
    if s.offsets.iter().any(|o| !o.is_finite()) {
        return Some("a skeleton offset is not finite".into());
    }
    if m.betas.as_ref().is_some_and(|b| b.iter().any(|x| !x.is_finite())) {
        return Some("a shape coefficient is not finite".into());
    }
    None
}

fn fuzz<E>(name: &str, seed: Vec<u8>, read: impl Fn(&[u8]) -> Result<Motion, E>) {
    let read = |b: &[u8]| match read(b) {
        Ok(m) => {
            if let Some(why) = unsound(&m) {
                panic!("{name}: a mutated file was accepted as a motion no consumer can use: {why}");
            }
            true
        }
        Err(_) => false,
    };
    assert!(read(&seed), "{name}: the unmutated seed must parse");
    let mut runner = TestRunner::new(Config {
        cases: CASES,
        failure_persistence: None,
        ..Config::default()
    });
    // proptest wants an `Fn` test closure: count through cells.
    let accepted = std::cell::Cell::new(0usize);
    let total = std::cell::Cell::new(0usize);
    let case = |e: Vec<Edit>| {
        total.set(total.get() + 1);
        if read(&apply(&seed, &e)) {
            accepted.set(accepted.get() + 1);
        }
        Ok(())
    };
    runner.run(&edits(), case).unwrap();
    // A runner counts its cases over all its runs: a fresh one for the second strategy.
    let mut tokens = TestRunner::new(runner.config().clone());
    tokens.run(&token_edits(), case).unwrap();
    let (accepted, total) = (accepted.get(), total.get());
    assert!(
        accepted < total,
        "{name}: every one of {total} mutated files was accepted"
    );
    println!(
        "fuzz {name}: {total} cases ran, {accepted} mutated files accepted, {} rejected with errors, 0 panics",
        total - accepted
    );
}

#[test]
fn fuzz_deepmimic() {
    // The first 12 frames of the walk clip keep each case fast.
    let full = std::fs::read_to_string(sample("humanoid3d_walk.txt")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&full).unwrap();
    let short = serde_json::json!({"Loop": "wrap", "Frames": v["Frames"].as_array().unwrap()[..12]});
    fuzz("deepmimic", serde_json::to_vec(&short).unwrap(), |b| {
        deepmimic::parse(Path::new("f.txt"), b)
    });
}

#[test]
fn fuzz_bvh() {
    let mut m = deepmimic::read(&sample("humanoid3d_kick.txt")).unwrap();
    let j = m.joints();
    m.root_translation.truncate(8);
    m.rotations.truncate(8 * j);
    fuzz("bvh", bvh::write(&m).into_bytes(), |b| {
        bvh::parse(Path::new("f.bvh"), b, &bvh::BvhOptions::default())
    });
}

#[test]
fn fuzz_amass() {
    let poses: Vec<f64> = (0..72 * 4).map(|k| (k as f64 * 0.3).sin()).collect();
    let seed = amass_file::amass_npz(&poses, 72, &[0.5; 12], 60.0, "male");
    fuzz("amass", seed, |b| amass::parse(Path::new("f.npz"), b));
}

#[test]
fn fuzz_cloth3d() {
    let poses: Vec<f64> = (0..72 * 3).map(|k| (k as f64 * 0.3).sin()).collect();
    for compress in [false, true] {
        let seed = mat5::write::mat_file(
            "info",
            &[
                ("poses", mat5::write::double("poses", &[72, 3], &poses)),
                ("trans", mat5::write::double("trans", &[3, 3], &[0.1; 9])),
                ("gender", mat5::write::double("gender", &[1, 1], &[0.0])),
            ],
            compress,
        );
        fuzz(if compress { "cloth3d (compressed)" } else { "cloth3d" }, seed, |b| {
            cloth3d::parse(Path::new("info.mat"), b)
        });
    }
}

#[test]
fn fuzz_gltf() {
    let seed = gltf_file::small_gltf().into_bytes();
    fuzz("gltf", seed, |b| {
        gltf::parse(Path::new("f.gltf"), b, &gltf::GltfOptions::default())
    });
}
