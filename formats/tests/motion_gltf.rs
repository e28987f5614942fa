//! glTF skinned animation: a hand-built file (Armature node with 0.01 scale, three joints, rotation
//! and translation channels) sampled against hand-computed world positions.

use std::path::Path;

use drape_formats::motion::gltf::{GltfOptions, parse};
use glam::Vec3;

pub fn b64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in data.chunks(3) {
        let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        for i in 0..4 {
            if i <= c.len() {
                s.push(A[(n >> (18 - 6 * i)) as usize & 63] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// The test file: times [0, 1]; LeftUpLeg rotation identity → 90° about X; Hips translation
/// (0, 100, 0) → (50, 100, 0); units centimetres under an Armature scaled 0.01.
pub fn small_gltf() -> String {
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let floats: Vec<f32> = vec![
        0.0, 1.0, 0.0, 0.0, 0.0, 1.0, s, 0.0, 0.0, s, 0.0, 100.0, 0.0, 50.0, 100.0, 0.0,
    ];
    let bytes: Vec<u8> = floats.iter().flat_map(|f| f.to_le_bytes()).collect();
    format!(
        r#"{{
  "asset": {{"version": "2.0"}},
  "scene": 0, "scenes": [{{"nodes": [0]}}],
  "nodes": [
    {{"name": "Armature", "scale": [0.01, 0.01, 0.01], "children": [1]}},
    {{"name": "Hips", "translation": [0, 100, 0], "children": [2]}},
    {{"name": "LeftUpLeg", "translation": [10, 0, 0], "children": [3]}},
    {{"name": "LeftLeg", "translation": [0, -40, 0]}}
  ],
  "skins": [{{"joints": [1, 2, 3]}}],
  "buffers": [{{"byteLength": {len}, "uri": "data:application/octet-stream;base64,{data}"}}],
  "bufferViews": [{{"buffer": 0, "byteOffset": 0, "byteLength": {len}}}],
  "accessors": [
    {{"bufferView": 0, "byteOffset": 0, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0], "max": [1]}},
    {{"bufferView": 0, "byteOffset": 8, "componentType": 5126, "count": 2, "type": "VEC4"}},
    {{"bufferView": 0, "byteOffset": 40, "componentType": 5126, "count": 2, "type": "VEC3"}}
  ],
  "animations": [{{
    "samplers": [{{"input": 0, "output": 1, "interpolation": "LINEAR"}}, {{"input": 0, "output": 2}}],
    "channels": [{{"sampler": 0, "target": {{"node": 2, "path": "rotation"}}}}, {{"sampler": 1, "target": {{"node": 1, "path": "translation"}}}}]
  }}]
}}"#,
        len = bytes.len(),
        data = b64(&bytes)
    )
}

#[test]
fn samples_channels_into_world_positions() {
    let m = parse(
        Path::new("s.gltf"),
        small_gltf().as_bytes(),
        &GltfOptions {
            fps: 2.0,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!((m.frames(), m.joints()), (3, 3));
    let w = m.world(1); // t = 0.5
    // Hips (25, 100, 0) cm → (0.25, 1, 0) m; LeftUpLeg 10 cm to its +X; LeftLeg 40 cm below that,
    // turned 45° about X: (0, −0.4 cos 45°, −0.4 sin 45°).
    let c = 0.4 * std::f32::consts::FRAC_1_SQRT_2;
    let want = [
        Vec3::new(0.25, 1.0, 0.0),
        Vec3::new(0.35, 1.0, 0.0),
        Vec3::new(0.35, 1.0 - c, -c),
    ];
    for (j, p) in want.iter().enumerate() {
        assert!(w[j].1.distance(*p) < 1e-5, "joint {j}: {:?} vs {p:?}", w[j].1);
    }
    let e = parse(
        Path::new("s.gltf"),
        small_gltf()
            .replace("\"skins\": [{\"joints\": [1, 2, 3]}]", "\"skins\": []")
            .as_bytes(),
        &GltfOptions::default(),
    );
    assert!(e.unwrap_err().to_string().contains("skin"));
    let e = parse(Path::new("s.gltf"), b"{\"asset\":", &GltfOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("s.gltf"), "{e}");
}

/// Strings glTF does not define for an enum field, and indices past the arrays, are errors that name
/// the file, not panics inside the gltf crate (proptest found the `path` one).
#[test]
fn undefined_enum_strings_and_dangling_indices_are_errors() {
    let edits = [
        ("\"path\": \"rotation\"", "\"path\": \"wobble\""),
        ("\"interpolation\": \"LINEAR\"", "\"interpolation\": \"SMOOTH\""),
        ("\"type\": \"VEC4\"", "\"type\": \"VEC5\""),
        (
            "\"componentType\": 5126, \"count\": 2, \"type\": \"VEC3\"",
            "\"componentType\": 7, \"count\": 2, \"type\": \"VEC3\"",
        ),
        (
            "\"bufferView\": 0, \"byteOffset\": 40",
            "\"bufferView\": 3, \"byteOffset\": 40",
        ),
        ("\"bufferViews\": [{\"buffer\": 0", "\"bufferViews\": [{\"buffer\": 2"),
        // A mesh beside the skin whose POSITION names an accessor past the last: the gltf crate's
        // own validation follows that index unchecked and panicked (session 21).
        (
            "\"skins\": [",
            "\"meshes\": [{\"primitives\": [{\"attributes\": {\"POSITION\": 9}}]}], \"skins\": [",
        ),
    ];
    for (from, to) in edits {
        let text = small_gltf();
        assert!(text.contains(from), "the fixture has `{from}`");
        let e = parse(
            Path::new("s.gltf"),
            text.replace(from, to).as_bytes(),
            &GltfOptions::default(),
        )
        .expect_err(to)
        .to_string();
        assert!(e.contains("s.gltf"), "{to}: {e}");
    }
}
