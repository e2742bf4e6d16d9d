//! glTF 2.0 binary (`.glb`) of a triangle mesh: POSITION, NORMAL, COLOR_0 (RGBA8 normalised)
//! and u32 indices, in one buffer. Checked by the Khronos glTF validator in the tests.

use std::path::Path;

use serde_json::json;

use comvs_core::data::Mesh;

const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_BYTE: u32 = 5121;
const UNSIGNED_INT: u32 = 5125;
const TRIANGLES: u32 = 4;

/// The .glb bytes of `mesh`. An empty mesh gives a valid file with an empty scene.
pub fn to_glb(mesh: &Mesh) -> Vec<u8> {
    let n = mesh.positions.len();
    let mut bin: Vec<u8> = Vec::with_capacity(n * 28 + mesh.triangles.len() * 12);
    let mut json = json!({
        "asset": { "version": "2.0", "generator": concat!("comvs ", env!("CARGO_PKG_VERSION")) },
        "scene": 0,
    });
    if n == 0 || mesh.triangles.is_empty() {
        json["scenes"] = json!([{}]);
    } else {
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for p in &mesh.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
            bin.extend(p.iter().flat_map(|c| c.to_le_bytes()));
        }
        let normals_at = bin.len();
        for i in 0..n {
            let v = mesh.normals.get(i).copied().unwrap_or([0.0, 0.0, 1.0]);
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            // The validator wants unit normals.
            let v = if l > 0.0 && l.is_finite() {
                v.map(|c| c / l)
            } else {
                [0.0, 0.0, 1.0]
            };
            bin.extend(v.iter().flat_map(|c| c.to_le_bytes()));
        }
        let colors_at = bin.len();
        for i in 0..n {
            let c = mesh.colors.get(i).copied().unwrap_or([200; 3]);
            bin.extend([c[0], c[1], c[2], 255]);
        }
        let indices_at = bin.len();
        for t in &mesh.triangles {
            bin.extend(t.iter().flat_map(|i| i.to_le_bytes()));
        }
        let view = |offset: usize, length: usize, target: u32| json!({ "buffer": 0, "byteOffset": offset, "byteLength": length, "target": target });
        json["scenes"] = json!([{ "nodes": [0] }]);
        json["nodes"] = json!([{ "mesh": 0 }]);
        json["meshes"] = json!([{ "primitives": [{ "attributes": { "POSITION": 0, "NORMAL": 1, "COLOR_0": 2 }, "indices": 3, "mode": TRIANGLES }] }]);
        json["bufferViews"] = json!([
            view(0, normals_at, ARRAY_BUFFER),
            view(normals_at, colors_at - normals_at, ARRAY_BUFFER),
            view(colors_at, indices_at - colors_at, ARRAY_BUFFER),
            view(indices_at, bin.len() - indices_at, ELEMENT_ARRAY_BUFFER),
        ]);
        json["accessors"] = json!([
            { "bufferView": 0, "componentType": FLOAT, "count": n, "type": "VEC3", "min": lo, "max": hi },
            { "bufferView": 1, "componentType": FLOAT, "count": n, "type": "VEC3" },
            { "bufferView": 2, "componentType": UNSIGNED_BYTE, "normalized": true, "count": n, "type": "VEC4" },
            { "bufferView": 3, "componentType": UNSIGNED_INT, "count": mesh.triangles.len() * 3, "type": "SCALAR" },
        ]);
        json["buffers"] = json!([{ "byteLength": bin.len() }]);
    }
    let mut json_bytes = serde_json::to_vec(&json).expect("json");
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let has_bin = !bin.is_empty();
    let total = 12 + 8 + json_bytes.len() + if has_bin { 8 + bin.len() } else { 0 };
    let mut out = Vec::with_capacity(total);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((json_bytes.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(json_bytes);
    if has_bin {
        out.extend((bin.len() as u32).to_le_bytes());
        out.extend(b"BIN\0");
        out.extend(bin);
    }
    out
}

pub fn write_glb(path: &Path, mesh: &Mesh) -> std::io::Result<()> {
    std::fs::write(path, to_glb(mesh))
}
