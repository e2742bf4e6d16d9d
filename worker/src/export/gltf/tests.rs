//! Tests of the glb writer and reader together (a written glb is read back).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

use gltf::json::validation::{Checked, USize64};
use gltf::json::{self, Index};

use comvs_core::data::Mesh;

use super::write::{accessor, view};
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

/// An octahedron with normals and colours that span the sRGB range.
fn octahedron() -> Mesh {
    let mut m = Mesh {
        positions: vec![
            [1.5, 0.25, -0.5],
            [-0.5, 0.25, -0.5],
            [0.5, 1.25, -0.5],
            [0.5, -0.75, -0.5],
            [0.5, 0.25, 0.5],
            [0.5, 0.25, -1.5],
        ],
        normals: Vec::new(),
        colors: vec![
            [0, 1, 2],
            [3, 10, 11],
            [12, 40, 64],
            [127, 128, 129],
            [200, 230, 250],
            [253, 254, 255],
        ],
        triangles: vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ],
    };
    m.compute_normals();
    m
}

fn close(a: [f32; 3], b: [f64; 3], tol: f64) -> bool {
    (0..3).all(|k| (a[k] as f64 - b[k]).abs() <= tol)
}

#[test]
fn read_glb_gives_back_what_to_glb_wrote() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mesh.glb");
    let mesh = octahedron();
    let up = [0.3, -0.2, 0.9];
    std::fs::write(&path, to_glb(&mesh, Some(up))).unwrap();
    let back = read_glb(&path).unwrap();
    assert_eq!(back.triangles, mesh.triangles);
    assert_eq!(back.colors.len(), mesh.colors.len());
    for (a, b) in back.colors.iter().zip(&mesh.colors) {
        assert!((0..3).all(|k| a[k].abs_diff(b[k]) <= 1), "{a:?} vs {b:?}");
    }
    // The node turned up onto +Y: undoing it gives the capture's coordinates.
    let mut back = back;
    scene_to_capture(&mut back, Some(up));
    for (i, p) in mesh.positions.iter().enumerate() {
        let q = back.positions[i].map(|c| c as f64);
        assert!(close(*p, q, 1e-5), "vertex {i}: {p:?} vs {q:?}");
        let n = back.normals[i].map(|c| c as f64);
        assert!(close(mesh.normals[i], n, 1e-5), "normal {i}");
    }
    // No up direction: no rotation, positions as they were.
    std::fs::write(&path, to_glb(&mesh, None)).unwrap();
    let back = read_glb(&path).unwrap();
    assert_eq!(back.positions, mesh.positions);
    // An empty mesh is an empty scene.
    std::fs::write(&path, to_glb(&Mesh::default(), None)).unwrap();
    assert_eq!(read_glb(&path).unwrap(), Mesh::default());
}

#[test]
fn node_hierarchies_compose_and_missing_normals_are_computed() {
    let mesh = octahedron();
    let up = [0.0, 0.0, 1.0];
    let glb = to_glb(&mesh, Some(up));
    let parsed = gltf::binary::Glb::from_slice(&glb).unwrap();
    let mut root: json::Root = json::deserialize::from_slice(&parsed.json).unwrap();
    // Without NORMAL, under a parent that scales by 2 and moves by (1, 2, 3).
    root.meshes[0].primitives[0]
        .attributes
        .remove(&Checked::Valid(json::mesh::Semantic::Normals));
    let child = Index::new(0);
    let parent = root.push(json::Node {
        children: Some(vec![child]),
        translation: Some([1.0, 2.0, 3.0]),
        scale: Some([2.0, 2.0, 2.0]),
        ..Default::default()
    });
    root.scenes[0].nodes = vec![parent];
    let json = json::serialize::to_vec(&root).unwrap();
    let edited = gltf::binary::Glb {
        header: parsed.header,
        json: Cow::Owned(json),
        bin: parsed.bin.clone(),
    }
    .to_vec()
    .unwrap();
    let back = from_glb(&edited, Path::new("edited.glb")).unwrap();
    let q = glam::DQuat::from_array(up_to_y(up));
    for (i, p) in mesh.positions.iter().enumerate() {
        let want = glam::DVec3::new(1.0, 2.0, 3.0)
            + 2.0 * (q * glam::DVec3::from_array(p.map(|c| c as f64)));
        assert!(
            close(back.positions[i], want.to_array(), 1e-5),
            "vertex {i}"
        );
        // Computed from the triangles: the rotated normals of the original.
        let n = q * glam::DVec3::from_array(mesh.normals[i].map(|c| c as f64));
        assert!(close(back.normals[i], n.to_array(), 1e-5), "normal {i}");
    }
    assert_eq!(back.triangles, mesh.triangles);

    // A mirroring parent flips the winding back to counter-clockwise.
    root.nodes[parent.value()].scale = Some([-1.0, 1.0, 1.0]);
    let edited = gltf::binary::Glb {
        header: parsed.header,
        json: Cow::Owned(json::serialize::to_vec(&root).unwrap()),
        bin: parsed.bin.clone(),
    }
    .to_vec()
    .unwrap();
    let back = from_glb(&edited, Path::new("mirrored.glb")).unwrap();
    let flipped: Vec<[u32; 3]> = mesh.triangles.iter().map(|t| [t[0], t[2], t[1]]).collect();
    assert_eq!(back.triangles, flipped);

    // A cycle is an error, not an endless walk.
    root.nodes[0].children = Some(vec![parent]);
    let cyclic = gltf::binary::Glb {
        header: parsed.header,
        json: Cow::Owned(json::serialize::to_vec(&root).unwrap()),
        bin: parsed.bin.clone(),
    }
    .to_vec()
    .unwrap();
    let e = from_glb(&cyclic, Path::new("cyclic.glb"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("cyclic.glb") && e.contains("not a tree"), "{e}");
}

/// Another tool's kind of glb: u8 RGBA colours and u16 indices, a primitive without
/// indices or COLOR_0 whose material gives the colour, a primitive of lines.
#[test]
fn other_accessor_types_materials_and_modes_are_read() {
    use json::accessor::{ComponentType, Type};
    use json::buffer::Target;
    let mut root = json::Root::default();
    let mut bin: Vec<u8> = Vec::new();
    let positions = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    for p in positions {
        bin.extend(p.iter().flat_map(|c| c.to_le_bytes()));
    }
    let rgba: [[u8; 4]; 3] = [[0, 64, 255, 255], [128, 128, 128, 0], [255, 1, 2, 9]];
    bin.extend(rgba.iter().flatten());
    bin.extend([0u16, 2, 1].iter().flat_map(|i| i.to_le_bytes()));
    bin.extend([0, 0]);
    let v_pos = view(&mut root, 0, 36, Target::ArrayBuffer);
    let v_col = view(&mut root, 36, 12, Target::ArrayBuffer);
    let v_idx = view(&mut root, 48, 6, Target::ElementArrayBuffer);
    let bounds = Some(([0.0; 3], [1.0, 1.0, 0.0]));
    let pos = accessor(
        &mut root,
        v_pos,
        3,
        ComponentType::F32,
        Type::Vec3,
        false,
        bounds,
    );
    let col = accessor(
        &mut root,
        v_col,
        3,
        ComponentType::U8,
        Type::Vec4,
        true,
        None,
    );
    let idx = accessor(
        &mut root,
        v_idx,
        3,
        ComponentType::U16,
        Type::Scalar,
        false,
        None,
    );
    root.push(json::Buffer {
        byte_length: USize64::from(bin.len()),
        extensions: None,
        extras: Default::default(),
        name: None,
        uri: None,
    });
    let grey = root.push(json::Material {
        pbr_metallic_roughness: json::material::PbrMetallicRoughness {
            base_color_factor: json::material::PbrBaseColorFactor([0.5, 0.5, 0.5, 1.0]),
            ..Default::default()
        },
        ..Default::default()
    });
    let primitive = |colors: bool, indices, material, mode| {
        let mut attributes =
            BTreeMap::from([(Checked::Valid(json::mesh::Semantic::Positions), pos)]);
        if colors {
            attributes.insert(Checked::Valid(json::mesh::Semantic::Colors(0)), col);
        }
        json::mesh::Primitive {
            attributes,
            extensions: None,
            extras: Default::default(),
            indices,
            material,
            mode: Checked::Valid(mode),
            targets: None,
        }
    };
    let mesh = root.push(json::Mesh {
        extensions: None,
        extras: Default::default(),
        name: None,
        primitives: vec![
            primitive(true, Some(idx), None, json::mesh::Mode::Triangles),
            primitive(false, None, Some(grey), json::mesh::Mode::Triangles),
            primitive(true, None, None, json::mesh::Mode::Lines),
        ],
        weights: None,
    });
    let node = root.push(json::Node {
        mesh: Some(mesh),
        ..Default::default()
    });
    let scene = root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        name: None,
        nodes: vec![node],
    });
    root.scene = Some(scene);
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: 0,
        },
        json: Cow::Owned(json::serialize::to_vec(&root).unwrap()),
        bin: Some(Cow::Owned(bin)),
    }
    .to_vec()
    .unwrap();
    let m = from_glb(&glb, Path::new("other.glb")).unwrap();
    assert_eq!(m.positions[..3], positions);
    assert_eq!(m.positions[3..], positions);
    assert_eq!(m.triangles, vec![[0, 2, 1], [3, 4, 5]]);
    for (i, c) in rgba.iter().enumerate() {
        let want = [0, 1, 2].map(|k| linear_to_srgb_u8(c[k] as f32 / 255.0));
        assert_eq!(m.colors[i], want);
    }
    assert_eq!(m.colors[3..], [[188; 3]; 3]);
    // Normals from the triangles: the first faces -z, the second +z.
    assert_eq!(m.normals[..3], [[0.0, 0.0, -1.0]; 3]);
    assert_eq!(m.normals[3..], [[0.0, 0.0, 1.0]; 3]);

    // An index past the vertices is an error naming the file.
    let mut bad = glb.clone();
    let at = bad.len() - 4;
    bad[at..at + 2].copy_from_slice(&7u16.to_le_bytes());
    let e = from_glb(&bad, Path::new("other.glb"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("other.glb") && e.contains("vertex index 7 out of range"),
        "{e}"
    );
}

#[test]
fn files_that_are_not_glb_are_errors_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let ply = dir.path().join("mesh.ply");
    octahedron().write_ply(&ply).unwrap();
    let e = read_glb(&ply).unwrap_err();
    assert!(matches!(e, GlbError::NotGlb { .. }), "{e}");
    assert!(e.to_string().contains("mesh.ply"), "{e}");

    let truncated = dir.path().join("truncated.glb");
    std::fs::write(&truncated, &to_glb(&octahedron(), None)[..200]).unwrap();
    let e = read_glb(&truncated).unwrap_err().to_string();
    assert!(e.contains("truncated.glb"), "{e}");

    let missing = dir.path().join("missing.glb");
    let e = read_glb(&missing).unwrap_err();
    assert!(matches!(e, GlbError::Io { .. }) && e.to_string().contains("missing.glb"));
}

#[test]
fn colours_are_encoded_back_to_srgb() {
    for c in 0..=255u8 {
        let l = srgb_to_linear_u16(c) as f32 / 65535.0;
        assert_eq!(linear_to_srgb_u8(l), c);
    }
    assert_eq!(linear_to_srgb_u8(-1.0), 0);
    assert_eq!(linear_to_srgb_u8(2.0), 255);
    assert_eq!(linear_to_srgb_u8(f32::NAN), 0);
}

#[test]
fn colours_are_decoded_to_linear() {
    assert_eq!(srgb_to_linear_u16(0), 0);
    assert_eq!(srgb_to_linear_u16(255), 65535);
    // sRGB 128 is about 21.6 % linear: stored sRGB bytes would look washed out.
    let mid = srgb_to_linear_u16(128) as f64 / 65535.0;
    assert!((mid - 0.2158).abs() < 1e-3, "{mid}");
}
