//! The glb writer: one buffer (positions, normals, linear colours, u32 indices), a
//! non-metallic double-sided material, the node turning the capture's up onto +Y.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

use gltf::json::validation::{Checked, USize64};
use gltf::json::{self, Index};

use comvs_core::data::Mesh;

use super::{srgb_to_linear_u16, up_to_y};

/// One tightly packed buffer view of the binary chunk.
pub(super) fn view(
    root: &mut json::Root,
    offset: usize,
    length: usize,
    target: json::buffer::Target,
) -> Index<json::buffer::View> {
    root.push(json::buffer::View {
        buffer: Index::new(0),
        byte_length: USize64::from(length),
        byte_offset: Some(USize64::from(offset)),
        byte_stride: None,
        extensions: None,
        extras: Default::default(),
        name: None,
        target: Some(Checked::Valid(target)),
    })
}

pub(super) fn accessor(
    root: &mut json::Root,
    view: Index<json::buffer::View>,
    count: usize,
    component: json::accessor::ComponentType,
    type_: json::accessor::Type,
    normalized: bool,
    bounds: Option<([f32; 3], [f32; 3])>,
) -> Index<json::Accessor> {
    root.push(json::Accessor {
        buffer_view: Some(view),
        byte_offset: None,
        count: USize64::from(count),
        component_type: Checked::Valid(json::accessor::GenericComponentType(component)),
        extensions: None,
        extras: Default::default(),
        type_: Checked::Valid(type_),
        min: bounds.map(|(lo, _)| json::Value::from(lo.to_vec())),
        max: bounds.map(|(_, hi)| json::Value::from(hi.to_vec())),
        name: None,
        normalized,
        sparse: None,
    })
}

/// The .glb bytes of `mesh`, its node turning `up` (the capture's up direction, when known)
/// onto glTF's +Y. An empty mesh gives a valid file with an empty scene.
pub fn to_glb(mesh: &Mesh, up: Option<[f64; 3]>) -> Vec<u8> {
    use json::accessor::{ComponentType, Type};
    use json::buffer::Target;
    let n = mesh.positions.len();
    let mut root = json::Root {
        asset: json::Asset {
            generator: Some(concat!("comvs ", env!("CARGO_PKG_VERSION")).into()),
            ..Default::default()
        },
        ..Default::default()
    };
    let mut bin: Vec<u8> = Vec::new();
    let mut scene = json::Scene {
        extensions: None,
        extras: Default::default(),
        name: None,
        nodes: Vec::new(),
    };
    if n > 0 && !mesh.triangles.is_empty() {
        bin.reserve(n * 20 + mesh.triangles.len() * 12);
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
        let v_pos = view(&mut root, 0, normals_at, Target::ArrayBuffer);
        let v_nrm = view(
            &mut root,
            normals_at,
            colors_at - normals_at,
            Target::ArrayBuffer,
        );
        let v_col = view(
            &mut root,
            colors_at,
            indices_at - colors_at,
            Target::ArrayBuffer,
        );
        let v_idx = view(
            &mut root,
            indices_at,
            bin.len() - indices_at,
            Target::ElementArrayBuffer,
        );
        let positions = accessor(
            &mut root,
            v_pos,
            n,
            ComponentType::F32,
            Type::Vec3,
            false,
            Some((lo, hi)),
        );
        let normals = accessor(
            &mut root,
            v_nrm,
            n,
            ComponentType::F32,
            Type::Vec3,
            false,
            None,
        );
        let colors = accessor(
            &mut root,
            v_col,
            n,
            ComponentType::U16,
            Type::Vec4,
            true,
            None,
        );
        let indices = accessor(
            &mut root,
            v_idx,
            mesh.triangles.len() * 3,
            ComponentType::U32,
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
        // Non-metallic and fully rough: the glTF default (metallic 1) renders a scan dark.
        let material = root.push(json::Material {
            name: Some("vertex colour".into()),
            pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                metallic_factor: json::material::StrengthFactor(0.0),
                roughness_factor: json::material::StrengthFactor(1.0),
                ..Default::default()
            },
            double_sided: true,
            ..Default::default()
        });
        let attributes = BTreeMap::from([
            (Checked::Valid(json::mesh::Semantic::Positions), positions),
            (Checked::Valid(json::mesh::Semantic::Normals), normals),
            (Checked::Valid(json::mesh::Semantic::Colors(0)), colors),
        ]);
        let mesh_index = root.push(json::Mesh {
            extensions: None,
            extras: Default::default(),
            name: None,
            primitives: vec![json::mesh::Primitive {
                attributes,
                extensions: None,
                extras: Default::default(),
                indices: Some(indices),
                material: Some(material),
                mode: Checked::Valid(json::mesh::Mode::Triangles),
                targets: None,
            }],
            weights: None,
        });
        let rotation = up
            .filter(|u| u.iter().all(|c| c.is_finite()) && u.iter().any(|&c| c != 0.0))
            .map(up_to_y)
            .filter(|q| *q != [0.0, 0.0, 0.0, 1.0])
            .map(|q| json::scene::UnitQuaternion(q.map(|c| c as f32)));
        let node = root.push(json::Node {
            mesh: Some(mesh_index),
            name: Some("reconstruction".into()),
            rotation,
            ..Default::default()
        });
        scene.nodes.push(node);
    }
    let scene = root.push(scene);
    root.scene = Some(scene);
    let json = json::serialize::to_vec(&root).expect("glTF JSON serialises");
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: 0, // to_vec computes it
        },
        json: Cow::Owned(json),
        bin: (!bin.is_empty()).then_some(Cow::Owned(bin)),
    };
    glb.to_vec().expect("writing to memory cannot fail")
}

pub fn write_glb(path: &Path, mesh: &Mesh, up: Option<[f64; 3]>) -> std::io::Result<()> {
    std::fs::write(path, to_glb(mesh, up))
}
