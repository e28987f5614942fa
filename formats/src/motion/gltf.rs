//! glTF 2.0 / GLB skinned animations (the gltf crate parses; buffers are resolved here: the GLB blob,
//! files beside the `.gltf`, or base64 data URIs).
//!
//! The skeleton is a skin's joints (skin 0 unless told), each joint's parent its nearest joint
//! ancestor; node rest translations and rotations become offsets and rest rotations (glTF joints carry
//! rest rotations, unlike BVH). Non-joint ancestors of the root (an `Armature` node with a Z-up fix or
//! a 0.01 scale) are baked into the root, and their uniform scale into all lengths: glTF is metres and
//! Y up, so nothing else is converted. The animation (0 unless told) is sampled at `fps`: LINEAR
//! (slerp for rotations), STEP, and CUBICSPLINE (its values, tangents ignored).

use std::path::Path;

use glam::{Quat, Vec3};
use gltf::animation::{Interpolation, Property, util::ReadOutputs};
use gltf::json::validation::Checked;

use super::{At, Motion, MotionError, Skeleton, SkeletonKind};

#[derive(Clone, Debug)]
pub struct GltfOptions {
    pub skin: usize,
    pub animation: usize,
    /// Sampling rate of the output motion.
    pub fps: f32,
}

impl Default for GltfOptions {
    fn default() -> Self {
        GltfOptions {
            skin: 0,
            animation: 0,
            fps: 30.0,
        }
    }
}

pub fn read(path: &Path, opts: &GltfOptions) -> Result<Motion, MotionError> {
    parse(path, &super::read_bytes(path)?, opts)
}

/// Why a glTF's buffers could not be loaded: a bad buffer (the message), or an external file unread.
pub(crate) enum BufferError {
    Invalid(String),
    Io(std::path::PathBuf, std::io::Error),
}

/// Every buffer of a parsed glTF/GLB: the GLB's binary chunk, a base64 data URI, or a file beside
/// `path`; each at least as long as it declares. Shared by the motion and the static-mesh readers.
pub(crate) fn load_buffers(path: &Path, g: &gltf::Gltf) -> Result<Vec<Vec<u8>>, BufferError> {
    let bad = |m: &str| BufferError::Invalid(m.into());
    let mut buffers = Vec::new();
    for b in g.document.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => g.blob.clone().ok_or_else(|| bad("GLB has no binary chunk"))?,
            gltf::buffer::Source::Uri(uri) => {
                if let Some(rest) = uri.strip_prefix("data:") {
                    let b64 = rest
                        .split_once(";base64,")
                        .map(|x| x.1)
                        .ok_or_else(|| bad("data URI is not base64"))?;
                    base64_decode(b64).ok_or_else(|| bad("bad base64 data URI"))?
                } else {
                    let p = path.parent().unwrap_or(Path::new(".")).join(uri);
                    std::fs::read(&p).map_err(|e| BufferError::Io(p, e))?
                }
            }
        };
        if data.len() < b.length() {
            return Err(BufferError::Invalid(format!(
                "buffer {} holds {} bytes, declares {}",
                b.index(),
                data.len(),
                b.length()
            )));
        }
        buffers.push(data);
    }
    Ok(buffers)
}

pub(crate) fn base64_decode(s: &str) -> Option<Vec<u8>> {
    let val = |c: u8| -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            _ => return None,
        } as u32)
    };
    let bytes: Vec<u8> = s.bytes().filter(|c| !c.is_ascii_whitespace() && *c != b'=').collect();
    let mut out = Vec::with_capacity(bytes.len() * 3 / 4);
    for chunk in bytes.chunks(4) {
        let mut n = 0u32;
        for (i, &c) in chunk.iter().enumerate() {
            n |= val(c)? << (18 - 6 * i);
        }
        let k = chunk.len();
        if k < 2 {
            return None;
        }
        out.push((n >> 16) as u8);
        if k > 2 {
            out.push((n >> 8) as u8);
        }
        if k > 3 {
            out.push(n as u8);
        }
    }
    Some(out)
}

/// Parse glTF JSON or GLB bytes; `path` names errors and resolves relative buffer files.
pub fn parse(path: &Path, bytes: &[u8], opts: &GltfOptions) -> Result<Motion, MotionError> {
    let bad = |field: &str, m: String| MotionError::invalid(path, At::default(), field, m);
    if !(opts.fps.is_finite() && opts.fps > 0.0) {
        return Err(bad("fps", format!("sampling rate must be > 0, got {}", opts.fps)));
    }
    let g = parse_validated(bytes).map_err(|(field, m)| bad(field, m))?;
    let doc = &g.document;
    let buffers = load_buffers(path, &g).map_err(|e| match e {
        BufferError::Invalid(m) => bad("buffers", m),
        BufferError::Io(p, e) => MotionError::io(&p, e),
    })?;
    let skin = doc.skins().nth(opts.skin).ok_or_else(|| {
        let n = doc.skins().len();
        let morphs = doc
            .meshes()
            .any(|m| m.primitives().any(|p| p.morph_targets().len() > 0));
        bad(
            "skins",
            match (n, morphs) {
                (0, true) => "no skin: this is a mesh cache (morph-target animation, as `drape run` and \
                                  `drape body pose` write it), not a skeleton; a motion is read from a skin \
                                  and its animation (export the armature, or use the drape run's skinned \
                                  `--with-body` GLB)"
                    .into(),
                (0, false) => "no skin: a motion is read from a skin (skeleton) and its animation".into(),
                _ => format!("no skin {} (the file has {n})", opts.skin),
            },
        )
    })?;
    let joint_nodes: Vec<gltf::Node> = skin.joints().collect();
    let nodes: Vec<gltf::Node> = doc.nodes().collect();
    let mut node_parent = vec![None; nodes.len()];
    for n in &nodes {
        for c in n.children() {
            node_parent[c.index()] = Some(n.index());
        }
    }
    let joint_of = |node: usize| joint_nodes.iter().position(|j| j.index() == node);
    // Parent joint: nearest joint ancestor. Order joints parents-first.
    let jparent: Vec<Option<usize>> = joint_nodes
        .iter()
        .map(|j| {
            let mut p = node_parent[j.index()];
            while let Some(pi) = p {
                if let Some(k) = joint_of(pi) {
                    return Some(k);
                }
                p = node_parent[pi];
            }
            None
        })
        .collect();
    let roots: Vec<usize> = (0..joint_nodes.len()).filter(|&j| jparent[j].is_none()).collect();
    if roots.len() != 1 {
        return Err(bad(
            "skins",
            format!("skin {} has {} root joints; one is needed", opts.skin, roots.len()),
        ));
    }
    let mut order = vec![];
    let mut stack = vec![roots[0]];
    while let Some(j) = stack.pop() {
        order.push(j);
        stack.extend((0..joint_nodes.len()).rev().filter(|&c| jparent[c] == Some(j)));
    }
    if order.len() != joint_nodes.len() {
        return Err(bad("skins", "the skin's joints do not form one tree".into()));
    }
    let new_index = |j: usize| order.iter().position(|&o| o == j).unwrap();
    // World transform of the root's non-joint ancestors (rotation, translation, uniform scale).
    let (mut ar, mut at, mut ascale) = (Quat::IDENTITY, Vec3::ZERO, 1.0f32);
    let mut chain = vec![];
    let mut p = node_parent[joint_nodes[roots[0]].index()];
    while let Some(pi) = p {
        chain.push(pi);
        p = node_parent[pi];
    }
    for &n in chain.iter().rev() {
        let (t, r, s) = nodes[n].transform().decomposed();
        let s = (s[0] + s[1] + s[2]) / 3.0;
        at += ar * Vec3::from(t) * ascale;
        ar = (ar * Quat::from_array(r)).normalize();
        ascale *= s;
    }
    let rest: Vec<(Vec3, Quat)> = order
        .iter()
        .map(|&j| {
            let (t, r, _) = joint_nodes[j].transform().decomposed();
            (Vec3::from(t), Quat::from_array(r).normalize())
        })
        .collect();
    let names: Vec<String> = order
        .iter()
        .enumerate()
        .map(|(k, &j)| joint_nodes[j].name().map_or(format!("joint_{k}"), str::to_string))
        .collect();
    let skeleton = Skeleton {
        kind: SkeletonKind::detect(&names),
        parents: order.iter().map(|&j| jparent[j].map(new_index)).collect(),
        offsets: rest
            .iter()
            .enumerate()
            .map(|(k, (t, _))| if k == 0 { at + ar * *t * ascale } else { *t * ascale })
            .collect(),
        rest_rotations: rest
            .iter()
            .enumerate()
            .map(|(k, (_, r))| if k == 0 { ar * *r } else { *r })
            .collect(),
        end_offsets: vec![None; order.len()],
        names,
    };
    let anim = doc
        .animations()
        .nth(opts.animation)
        .ok_or_else(|| bad("animations", format!("no animation {}", opts.animation)))?;
    // Per joint: optional rotation and translation tracks (times, values).
    let jn = order.len();
    let mut rot_tracks: Vec<Option<Track<Quat>>> = vec![None; jn];
    let mut tr_tracks: Vec<Option<Track<Vec3>>> = vec![None; jn];
    let (mut t0, mut t1) = (f32::INFINITY, f32::NEG_INFINITY);
    for ch in anim.channels() {
        let Some(j) = joint_of(ch.target().node().index()).map(new_index) else {
            continue;
        };
        let interp = ch.sampler().interpolation();
        let reader = ch.reader(|b| buffers.get(b.index()).map(|v| &v[..]));
        let field = format!("animation {} channel on `{}`", opts.animation, skeleton.names[j]);
        let times: Vec<f32> = reader
            .read_inputs()
            .ok_or_else(|| bad(&field, "no key times".into()))?
            .collect();
        if times.is_empty() || times.iter().any(|t| !t.is_finite()) || times.windows(2).any(|w| w[1] < w[0]) {
            return Err(bad(&field, "key times are empty, not finite or not increasing".into()));
        }
        let per_key = if interp == Interpolation::CubicSpline { 3 } else { 1 };
        let pick = |k: usize| if per_key == 3 { 3 * k + 1 } else { k };
        match (ch.target().property(), reader.read_outputs()) {
            (Property::Rotation, Some(ReadOutputs::Rotations(r))) => {
                let all: Vec<Quat> = r.into_f32().map(Quat::from_array).collect();
                if all.len() != times.len() * per_key {
                    return Err(bad(
                        &field,
                        format!("{} rotation values for {} keys", all.len(), times.len()),
                    ));
                }
                let v: Vec<Quat> = (0..times.len()).map(|k| all[pick(k)]).collect();
                if let Some(k) = v.iter().position(|q| !q.is_finite() || q.length() < 0.5) {
                    return Err(MotionError::invalid(
                        path,
                        At {
                            line: None,
                            frame: Some(k),
                        },
                        field,
                        "rotation key is not a unit quaternion",
                    ));
                }
                rot_tracks[j] = Some((times.clone(), v.into_iter().map(Quat::normalize).collect(), interp));
            }
            (Property::Translation, Some(ReadOutputs::Translations(t))) => {
                let all: Vec<Vec3> = t.map(Vec3::from).collect();
                if all.len() != times.len() * per_key {
                    return Err(bad(
                        &field,
                        format!("{} translation values for {} keys", all.len(), times.len()),
                    ));
                }
                let v: Vec<Vec3> = (0..times.len()).map(|k| all[pick(k)]).collect();
                if let Some(k) = v.iter().position(|p| !p.is_finite()) {
                    return Err(MotionError::invalid(
                        path,
                        At {
                            line: None,
                            frame: Some(k),
                        },
                        field,
                        "translation key is not finite",
                    ));
                }
                tr_tracks[j] = Some((times.clone(), v, interp));
            }
            _ => continue,
        }
        t0 = t0.min(times[0]);
        t1 = t1.max(*times.last().unwrap());
    }
    if !t0.is_finite() {
        return Err(bad(
            "animations",
            format!("animation {} animates none of the skin's joints", opts.animation),
        ));
    }
    let frames = ((t1 - t0) * opts.fps).round() as usize + 1;
    if frames > 10_000_000 {
        return Err(bad(
            "animations",
            format!("{frames} frames at {} fps is too many", opts.fps),
        ));
    }
    let animated_t = tr_tracks.iter().skip(1).any(Option::is_some);
    let mut rotations = Vec::with_capacity(frames * jn);
    let mut translations = animated_t.then(|| Vec::with_capacity(frames * jn));
    let mut root = Vec::with_capacity(frames);
    for f in 0..frames {
        let t = t0 + f as f32 / opts.fps;
        for j in 0..jn {
            let r = rot_tracks[j]
                .as_ref()
                .map_or(rest[j].1, |(ts, v, i)| sample(ts, v, *i, t, |a, b, u| a.slerp(*b, u)));
            let p = tr_tracks[j]
                .as_ref()
                .map_or(rest[j].0, |(ts, v, i)| sample(ts, v, *i, t, |a, b, u| a.lerp(*b, u)));
            if j == 0 {
                rotations.push((ar * r).normalize());
                root.push(at + ar * p * ascale);
            } else {
                rotations.push(r);
            }
            if let Some(tr) = &mut translations {
                tr.push(if j == 0 { at + ar * p * ascale } else { p * ascale });
            }
        }
    }
    let m = Motion {
        source: path.to_path_buf(),
        fps: opts.fps,
        skeleton,
        root_translation: root,
        rotations,
        translations,
        betas: None,
        gender: None,
    };
    m.validate()?;
    Ok(m)
}

/// The document of glTF JSON or GLB bytes, validated as `gltf::Gltf::from_slice` would, but with the
/// indices that validation itself follows checked first: its primitive hook indexes the POSITION
/// accessor unchecked, so a primitive naming one past the last panicked inside the gltf crate
/// (found by mutation testing, session 21). Then [`check_indices`]. `Err((field, message))`.
pub(crate) fn parse_validated(bytes: &[u8]) -> Result<gltf::Gltf, (&'static str, String)> {
    use gltf::json::validation::Validate;
    let g =
        gltf::Gltf::from_slice_without_validation(bytes).map_err(|e| ("gltf", format!("not a valid glTF/GLB: {e}")))?;
    let j = g.document.as_json();
    let accessors = j.accessors.len();
    for (mi, m) in j.meshes.iter().enumerate() {
        for p in &m.primitives {
            let mut targets = p
                .targets
                .iter()
                .flatten()
                .flat_map(|t| [t.positions, t.normals, t.tangents])
                .flatten();
            let ok = p.attributes.values().all(|a| a.value() < accessors)
                && p.indices.is_none_or(|a| a.value() < accessors)
                && targets.all(|a| a.value() < accessors);
            if !ok {
                return Err((
                    "meshes",
                    format!("mesh {mi}: a primitive names an accessor that does not exist"),
                ));
            }
        }
    }
    if j.nodes
        .iter()
        .any(|n| n.mesh.is_some_and(|m| m.value() >= j.meshes.len()))
    {
        return Err(("nodes", "a node names a mesh that does not exist".into()));
    }
    let mut errors = Vec::new();
    j.validate(j, gltf::json::Path::new, &mut |path, e| {
        errors.push(format!("{}: {e}", path()))
    });
    if !errors.is_empty() {
        return Err((
            "gltf",
            format!("not a valid glTF/GLB: invalid glTF: {}", errors.join("; ")),
        ));
    }
    check_indices(&g.document).map_err(|m| ("gltf", m))?;
    Ok(g)
}

/// Index and enum checks the gltf crate's validation leaves to its accessors, which unwrap (fuzzed
/// files with a channel aimed at node 99999, or with an unknown `path` string, panicked inside
/// `Target::node` and `Target::property`).
pub(crate) fn check_indices(doc: &gltf::Document) -> Result<(), String> {
    let j = doc.as_json();
    let (nodes, accessors, views) = (j.nodes.len(), j.accessors.len(), j.buffer_views.len());
    for (ai, a) in j.animations.iter().enumerate() {
        for ch in &a.channels {
            if ch.target.node.value() >= nodes || ch.sampler.value() >= a.samplers.len() {
                return Err(format!(
                    "animation {ai}: a channel names a node or sampler that does not exist"
                ));
            }
            if !matches!(ch.target.path, Checked::Valid(_)) {
                return Err(format!(
                    "animation {ai}: a channel's target path is not one glTF defines"
                ));
            }
        }
        if a.samplers.iter().any(|s| !matches!(s.interpolation, Checked::Valid(_))) {
            return Err(format!(
                "animation {ai}: a sampler's interpolation is not one glTF defines"
            ));
        }
        if a.samplers
            .iter()
            .any(|s| s.input.value() >= accessors || s.output.value() >= accessors)
        {
            return Err(format!(
                "animation {ai}: a sampler names an accessor that does not exist"
            ));
        }
    }
    for (i, a) in j.accessors.iter().enumerate() {
        let typed = matches!(a.component_type, Checked::Valid(_)) && matches!(a.type_, Checked::Valid(_));
        let sparse_ok = a.sparse.as_ref().is_none_or(|s| {
            matches!(s.indices.component_type, Checked::Valid(_))
                && s.indices.buffer_view.value() < views
                && s.values.buffer_view.value() < views
        });
        if !typed || a.buffer_view.is_some_and(|v| v.value() >= views) || !sparse_ok {
            return Err(format!("accessor {i}: its type or buffer view is not valid"));
        }
    }
    if j.buffer_views.iter().any(|v| v.buffer.value() >= j.buffers.len()) {
        return Err("a buffer view names a buffer that does not exist".into());
    }
    for (si, s) in j.skins.iter().enumerate() {
        if s.joints.iter().any(|n| n.value() >= nodes) {
            return Err(format!("skin {si}: a joint names a node that does not exist"));
        }
    }
    for n in &j.nodes {
        if n.children.iter().flatten().any(|c| c.value() >= nodes) {
            return Err("a node names a child that does not exist".into());
        }
    }
    Ok(())
}

/// Key times (s), key values, interpolation.
type Track<T> = (Vec<f32>, Vec<T>, Interpolation);

/// Sample a keyed track at time `t` (clamped to its range).
fn sample<T: Copy>(times: &[f32], values: &[T], interp: Interpolation, t: f32, mix: impl Fn(&T, &T, f32) -> T) -> T {
    let k = times.partition_point(|&x| x <= t);
    if k == 0 {
        return values[0];
    }
    if k >= times.len() {
        return values[times.len() - 1];
    }
    let (a, b) = (times[k - 1], times[k]);
    if interp == Interpolation::Step || b <= a {
        return values[k - 1];
    }
    mix(&values[k - 1], &values[k], (t - a) / (b - a))
}
