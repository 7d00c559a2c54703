//! glTF files written by the tests: one mesh in an embedded buffer.

use irv_bake::{BakeError, Scene};

/// A unit quad in z = 0, facing +z (counter-clockwise): four xyz vertices.
pub const QUAD: [f32; 12] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0];

/// Imports glTF text as the file `test.gltf`.
pub fn load(text: &str) -> Result<Scene, BakeError> {
    Scene::from_slice(text.as_bytes(), std::path::Path::new("test.gltf"))
}

/// Standard base64 (what glTF data URIs use).
pub fn base64(data: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in data.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(T[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// A one-mesh glTF: `positions` (xyz triples) and `indices` in one embedded buffer, the
/// mesh on a node with `node` JSON fields merged in, plus top-level `extra` fields.
pub fn gltf(
    positions: &[f32],
    indices: &[u32],
    node: &str,
    extra: &str,
    declared: Option<usize>,
) -> String {
    gltf_with_uvs(positions, &[], indices, node, extra, declared)
}

/// [`gltf`] with texture coordinates (uv pairs, `TEXCOORD_0`) unless `uvs` is empty.
pub fn gltf_with_uvs(
    positions: &[f32],
    uvs: &[f32],
    indices: &[u32],
    node: &str,
    extra: &str,
    declared: Option<usize>,
) -> String {
    let mut bytes: Vec<u8> = positions.iter().flat_map(|v| v.to_le_bytes()).collect();
    let pos_len = bytes.len();
    bytes.extend(indices.iter().flat_map(|i| i.to_le_bytes()));
    let uv_at = bytes.len();
    bytes.extend(uvs.iter().flat_map(|v| v.to_le_bytes()));
    let len = declared.unwrap_or(bytes.len());
    let (uv_attribute, uv_accessor, uv_view) = if uvs.is_empty() {
        Default::default()
    } else {
        (
            r#", "TEXCOORD_0": 2"#.to_string(),
            format!(
                r#", {{"bufferView": 2, "componentType": 5126, "count": {}, "type": "VEC2"}}"#,
                uvs.len() / 2
            ),
            format!(
                r#", {{"buffer": 0, "byteOffset": {uv_at}, "byteLength": {}}}"#,
                uvs.len() * 4
            ),
        )
    };
    // glTF requires POSITION's bounds.
    let bound = |f: fn(f32, f32) -> f32, start: f32| {
        let b: Vec<String> = (0..3)
            .map(|a| {
                positions
                    .iter()
                    .skip(a)
                    .step_by(3)
                    .filter(|v| v.is_finite())
                    .fold(start, |x, &v| f(x, v))
                    .to_string()
            })
            .collect();
        b.join(", ")
    };
    let (lo, hi) = (
        bound(f32::min, f32::INFINITY),
        bound(f32::max, f32::NEG_INFINITY),
    );
    format!(
        r#"{{
  "asset": {{"version": "2.0"}},
  "scene": 0,
  "scenes": [{{"nodes": [0]}}],
  "nodes": [{{"mesh": 0, "name": "n0"{node}}}],
  "meshes": [{{"name": "quad", "primitives": [{{"attributes": {{"POSITION": 0{uv_attribute}}}, "indices": 1}}]}}],
  "accessors": [
    {{"bufferView": 0, "componentType": 5126, "count": {pc}, "type": "VEC3", "min": [{lo}], "max": [{hi}]}},
    {{"bufferView": 1, "componentType": 5125, "count": {ic}, "type": "SCALAR"}}{uv_accessor}
  ],
  "bufferViews": [
    {{"buffer": 0, "byteOffset": 0, "byteLength": {pos_len}}},
    {{"buffer": 0, "byteOffset": {pos_len}, "byteLength": {il}}}{uv_view}
  ],
  "buffers": [{{"byteLength": {len}, "uri": "data:application/octet-stream;base64,{b64}"}}]
  {extra}
}}"#,
        pc = positions.len() / 3,
        ic = indices.len(),
        il = indices.len() * 4,
        b64 = base64(&bytes),
    )
}
