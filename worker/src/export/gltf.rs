//! glTF 2.0 binary (`.glb`) of a triangle mesh: POSITION, NORMAL, COLOR_0 and u32 indices, in
//! one buffer. Checked by the Khronos glTF validator in the tests.
//!
//! So that viewers show it as captured: a non-metallic, fully rough, double-sided material
//! whose base colour is the vertex colour (without one the glTF default is metallic 1, which
//! renders dark); COLOR_0 in linear RGB as glTF defines it (the mesh's sRGB bytes are
//! decoded, stored as normalised u16 so darks keep their precision); and the node rotates
//! the capture's up direction onto glTF's +Y. Vertex positions stay in the capture's world
//! frame (the node's rotation is the only change), so `mesh.ply` and the glb share coordinates
//! once the node transform is applied.

use std::path::Path;

use serde_json::json;

use comvs_core::data::Mesh;

const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_SHORT: u32 = 5123;
const UNSIGNED_INT: u32 = 5125;
const TRIANGLES: u32 = 4;

/// sRGB-encoded 8-bit → linear, as normalised u16.
fn srgb_to_linear_u16(c: u8) -> u16 {
    let c = c as f64 / 255.0;
    let l = if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    };
    (l * 65535.0).round() as u16
}

/// The unit quaternion (x, y, z, w), glTF's order, rotating `up` onto +Y.
fn up_to_y(up: [f64; 3]) -> [f64; 4] {
    let u = glam::DVec3::from_array(up).normalize();
    glam::DQuat::from_rotation_arc(u, glam::DVec3::Y).to_array()
}

/// The .glb bytes of `mesh`, its node turning `up` (the capture's up direction, when known)
/// onto glTF's +Y. An empty mesh gives a valid file with an empty scene.
pub fn to_glb(mesh: &Mesh, up: Option<[f64; 3]>) -> Vec<u8> {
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
            for v in [c[0], c[1], c[2], 255].map(srgb_to_linear_u16) {
                bin.extend(v.to_le_bytes());
            }
        }
        let indices_at = bin.len();
        for t in &mesh.triangles {
            bin.extend(t.iter().flat_map(|i| i.to_le_bytes()));
        }
        let view = |offset: usize, length: usize, target: u32| json!({ "buffer": 0, "byteOffset": offset, "byteLength": length, "target": target });
        json["scenes"] = json!([{ "nodes": [0] }]);
        let mut node = json!({ "mesh": 0, "name": "reconstruction" });
        if let Some(up) =
            up.filter(|u| u.iter().all(|c| c.is_finite()) && u.iter().any(|&c| c != 0.0))
        {
            let q = up_to_y(up);
            if q != [0.0, 0.0, 0.0, 1.0] {
                node["rotation"] = json!(q);
            }
        }
        json["nodes"] = json!([node]);
        json["materials"] = json!([{
            "name": "vertex colour",
            "pbrMetallicRoughness": { "baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0 },
            "doubleSided": true,
        }]);
        json["meshes"] = json!([{ "primitives": [{ "attributes": { "POSITION": 0, "NORMAL": 1, "COLOR_0": 2 }, "indices": 3, "material": 0, "mode": TRIANGLES }] }]);
        json["bufferViews"] = json!([
            view(0, normals_at, ARRAY_BUFFER),
            view(normals_at, colors_at - normals_at, ARRAY_BUFFER),
            view(colors_at, indices_at - colors_at, ARRAY_BUFFER),
            view(indices_at, bin.len() - indices_at, ELEMENT_ARRAY_BUFFER),
        ]);
        json["accessors"] = json!([
            { "bufferView": 0, "componentType": FLOAT, "count": n, "type": "VEC3", "min": lo, "max": hi },
            { "bufferView": 1, "componentType": FLOAT, "count": n, "type": "VEC3" },
            { "bufferView": 2, "componentType": UNSIGNED_SHORT, "normalized": true, "count": n, "type": "VEC4" },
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

pub fn write_glb(path: &Path, mesh: &Mesh, up: Option<[f64; 3]>) -> std::io::Result<()> {
    std::fs::write(path, to_glb(mesh, up))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
        (glam::DQuat::from_array(q) * glam::DVec3::from_array(v)).to_array()
    }

    #[test]
    fn the_node_rotation_takes_up_to_plus_y() {
        for up in [
            [0.0, 0.0, 1.0],
            [0.0, -1.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.3, -0.2, 0.9],
        ] {
            let q = up_to_y(up);
            let l = (up[0] * up[0] + up[1] * up[1] + up[2] * up[2]).sqrt();
            let r = rotate(q, up.map(|c| c / l));
            assert!(
                (r[0]).abs() < 1e-12 && (r[1] - 1.0).abs() < 1e-12 && r[2].abs() < 1e-12,
                "{up:?} -> {r:?}"
            );
        }
    }

    #[test]
    fn colours_are_decoded_to_linear() {
        assert_eq!(srgb_to_linear_u16(0), 0);
        assert_eq!(srgb_to_linear_u16(255), 65535);
        // sRGB 128 is about 21.6 % linear: stored sRGB bytes would look washed out.
        let mid = srgb_to_linear_u16(128) as f64 / 65535.0;
        assert!((mid - 0.2158).abs() < 1e-3, "{mid}");
    }
}
