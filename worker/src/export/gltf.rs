//! glTF 2.0 binary (`.glb`) of a triangle mesh: POSITION, NORMAL, COLOR_0 and u32 indices, in
//! one buffer, written with the `gltf` crate's types and GLB container. Checked by the Khronos
//! glTF validator and read back with the `gltf` crate in the tests.
//!
//! So that viewers show it as captured: a non-metallic, fully rough, double-sided material
//! whose base colour is the vertex colour (without one the glTF default is metallic 1, which
//! renders dark); COLOR_0 in linear RGB as glTF defines it (the mesh's sRGB bytes are
//! decoded, stored as normalised u16 so darks keep their precision); and the node rotates
//! the capture's up direction onto glTF's +Y. Vertex positions stay in the capture's world
//! frame (the node's rotation is the only change), so `mesh.ply` and the glb share coordinates
//! once the node transform is applied.
//!
//! [`read_glb`] reads a glb back (ours or another tool's) into a [`Mesh`]: the triangles of
//! the default scene with the node transforms applied, COLOR_0 encoded back to sRGB.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use gltf::json::validation::{Checked, USize64};
use gltf::json::{self, Index};

use comvs_core::data::Mesh;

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

/// One tightly packed buffer view of the binary chunk.
fn view(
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

fn accessor(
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

/// Undoes the node rotation [`to_glb`] adds: a mesh read from a glb ([`read_glb`], in the
/// glTF scene's Y-up frame) back in the capture's coordinates, given the capture's up.
pub fn scene_to_capture(mesh: &mut Mesh, up: Option<[f64; 3]>) {
    let Some(up) = up.filter(|u| u.iter().all(|c| c.is_finite()) && u.iter().any(|&c| c != 0.0))
    else {
        return;
    };
    let back = glam::DQuat::from_array(up_to_y(up)).inverse();
    let turn = |v: &mut [f32; 3]| {
        *v = (back * glam::DVec3::from_array(v.map(|c| c as f64)))
            .to_array()
            .map(|c| c as f32);
    };
    mesh.positions.iter_mut().for_each(turn);
    mesh.normals.iter_mut().for_each(turn);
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

#[derive(Debug, thiserror::Error)]
pub enum GlbError {
    #[error("cannot read {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: not a glb (binary glTF 2.0) file: {message}", path.display())]
    NotGlb { path: PathBuf, message: String },
    #[error("{}: {message}", path.display())]
    Format { path: PathBuf, message: String },
}

/// Linear (0–1) → sRGB-encoded 8-bit, the inverse of [`srgb_to_linear_u16`].
fn linear_to_srgb_u8(l: f32) -> u8 {
    let l = (l as f64).clamp(0.0, 1.0);
    let s = if l <= 0.0031308 {
        12.92 * l
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    };
    // `as` saturates, and a NaN becomes 0.
    (s * 255.0).round() as u8
}

/// A node's local transform in f64 (TRS composed as T · R · S).
fn local_matrix(node: &gltf::Node) -> glam::DMat4 {
    match node.transform() {
        gltf::scene::Transform::Matrix { matrix } => {
            glam::DMat4::from_cols_array_2d(&matrix.map(|c| c.map(|v| v as f64)))
        }
        gltf::scene::Transform::Decomposed {
            translation,
            rotation,
            scale,
        } => {
            let q = glam::DQuat::from_array(rotation.map(|v| v as f64));
            let q = if q.length_squared() > 0.0 {
                q.normalize()
            } else {
                glam::DQuat::IDENTITY
            };
            glam::DMat4::from_scale_rotation_translation(
                glam::DVec3::from_array(scale.map(|v| v as f64)),
                q,
                glam::DVec3::from_array(translation.map(|v| v as f64)),
            )
        }
    }
}

/// Reads a glb (binary glTF 2.0) into one mesh: every primitive of mode TRIANGLES of the
/// meshes in the default scene (the first scene when none is marked default, the root
/// nodes when there is no scene), each with its node's transform composed down the hierarchy
/// applied to positions and normals (a mirroring transform flips the winding back to
/// counter-clockwise). POSITION (f32 vec3) is required; NORMAL is optional (computed from the
/// triangles where missing); COLOR_0 (f32, normalised u8 or u16; vec3 or vec4, alpha
/// ignored) is optional, linear as glTF defines it, times the material's base colour factor,
/// and encoded to sRGB bytes (the inverse of [`to_glb`]). A primitive without COLOR_0 takes
/// its material's base colour factor, or [`DEFAULT_COLOR`](comvs_core::data::mesh::DEFAULT_COLOR)
/// without a material. Indices (u8, u16 or u32) are optional (absent: the vertices in order).
/// Textures are not read. Buffers must be in the file (its BIN chunk). Errors name the file.
pub fn read_glb(path: &Path) -> Result<Mesh, GlbError> {
    let bytes = std::fs::read(path).map_err(|source| GlbError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    from_glb(&bytes, path)
}

/// [`read_glb`] of glb `bytes`; `path` names them in errors.
pub fn from_glb(bytes: &[u8], path: &Path) -> Result<Mesh, GlbError> {
    use gltf::accessor::{DataType, Dimensions};
    let bad = |message: String| GlbError::Format {
        path: path.to_path_buf(),
        message,
    };
    let not_glb = |message: String| GlbError::NotGlb {
        path: path.to_path_buf(),
        message,
    };
    if !bytes.starts_with(b"glTF") {
        return Err(not_glb("it does not start with the magic \"glTF\"".into()));
    }
    let glb = gltf::binary::Glb::from_slice(bytes).map_err(|e| not_glb(e.to_string()))?;
    let mut value: serde_json::Value =
        serde_json::from_slice(&glb.json).map_err(|e| not_glb(format!("its JSON: {e}")))?;
    // A scene's `nodes` is optional in glTF 2.0 (to_glb leaves it out of an empty scene),
    // but the gltf crate requires it.
    if let Some(scenes) = value.get_mut("scenes").and_then(|s| s.as_array_mut()) {
        for scene in scenes.iter_mut().filter_map(|s| s.as_object_mut()) {
            scene
                .entry("nodes")
                .or_insert_with(|| serde_json::json!([]));
        }
    }
    let root: json::Root =
        serde_json::from_value(value).map_err(|e| not_glb(format!("its JSON: {e}")))?;
    let doc = gltf::Document::from_json(root).map_err(|e| not_glb(e.to_string()))?;
    let blob: &[u8] = glb.bin.as_deref().unwrap_or(&[]);
    // The data of each buffer: the BIN chunk, or None for an external one.
    let buffers: Vec<Option<&[u8]>> = doc
        .buffers()
        .map(|b| match b.source() {
            gltf::buffer::Source::Bin => Some(&blob[..b.length().min(blob.len())]),
            gltf::buffer::Source::Uri(_) => None,
        })
        .collect();
    // An accessor the reader can walk without overflow or a panic: a plain (not sparse)
    // accessor of one of `types` × `dims`, its elements inside its view, its view inside a
    // buffer in the file.
    let check = |acc: &gltf::Accessor,
                 what: &str,
                 types: &[DataType],
                 dims: &[Dimensions]|
     -> Result<(), GlbError> {
        let i = acc.index();
        let (t, d) = (acc.data_type(), acc.dimensions());
        if !types.contains(&t) || !dims.contains(&d) {
            return Err(bad(format!(
                "{what} accessor {i} is {t:?} {d:?}; expected one of {types:?} × {dims:?}"
            )));
        }
        if acc.sparse().is_some() {
            return Err(bad(format!(
                "{what} accessor {i} is sparse, which is not supported"
            )));
        }
        let view = acc
            .view()
            .ok_or_else(|| bad(format!("{what} accessor {i} has no buffer view")))?;
        let buffer = view.buffer();
        let data = buffers[buffer.index()].ok_or_else(|| {
            bad(format!(
                "{what} accessor {i} reads buffer {}, which is outside the file; only \
                 self-contained glb files are read",
                buffer.index()
            ))
        })?;
        let size = acc.size();
        let stride = view.stride().unwrap_or(size);
        let view_fits = view
            .offset()
            .checked_add(view.length())
            .is_some_and(|end| end <= data.len());
        let elements_fit = acc.count() == 0
            || (stride >= size
                && (acc.count() - 1)
                    .checked_mul(stride)
                    .and_then(|x| x.checked_add(size))
                    .and_then(|x| x.checked_add(acc.offset()))
                    .is_some_and(|end| end <= view.length()));
        if !view_fits || !elements_fit {
            return Err(bad(format!(
                "{what} accessor {i} ({} elements) reaches past the data the file holds",
                acc.count()
            )));
        }
        Ok(())
    };

    // The nodes to start from, with their parents' transform (identity).
    let roots: Vec<gltf::Node> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(scene) => scene.nodes().collect(),
        None => {
            let mut child = vec![false; doc.nodes().len()];
            for n in doc.nodes() {
                for c in n.children() {
                    child[c.index()] = true;
                }
            }
            doc.nodes().filter(|n| !child[n.index()]).collect()
        }
    };
    let mut stack: Vec<(gltf::Node, glam::DMat4)> = roots
        .into_iter()
        .map(|n| (n, glam::DMat4::IDENTITY))
        .collect();
    let mut mesh = Mesh::default();
    // Whether the file gave vertex i a usable normal.
    let mut has_normal: Vec<bool> = Vec::new();
    // glTF's nodes form trees: a node reached twice (a cycle, a shared child) is an error,
    // which also bounds the walk.
    let mut visited = vec![false; doc.nodes().len()];
    while let Some((node, parent)) = stack.pop() {
        if std::mem::replace(&mut visited[node.index()], true) {
            return Err(bad(format!(
                "node {} is reached twice: the node hierarchy is not a tree",
                node.index()
            )));
        }
        let world = parent * local_matrix(&node);
        for child in node.children() {
            stack.push((child, world));
        }
        let Some(m) = node.mesh() else {
            continue;
        };
        let linear = glam::DMat3::from_mat4(world);
        let det = linear.determinant();
        let normal_matrix = (det.abs() > 1e-300).then(|| linear.inverse().transpose());
        for prim in m.primitives() {
            let here = format!("mesh {} primitive {}", m.index(), prim.index());
            if prim.mode() != gltf::mesh::Mode::Triangles {
                tracing::debug!("{}: {here} is not triangles, skipped", path.display());
                continue;
            }
            let pos = prim
                .get(&gltf::Semantic::Positions)
                .ok_or_else(|| bad(format!("{here} has no POSITION")))?;
            let n = pos.count();
            check(&pos, "POSITION", &[DataType::F32], &[Dimensions::Vec3])?;
            if n == 0 {
                continue;
            }
            let normals = prim.get(&gltf::Semantic::Normals);
            let colors = prim.get(&gltf::Semantic::Colors(0));
            for (acc, what) in [(&normals, "NORMAL"), (&colors, "COLOR_0")] {
                if let Some(acc) = acc
                    && acc.count() != n
                {
                    return Err(bad(format!(
                        "{here}: {what} has {} elements for {n} positions",
                        acc.count()
                    )));
                }
            }
            if let Some(acc) = &normals {
                check(acc, "NORMAL", &[DataType::F32], &[Dimensions::Vec3])?;
            }
            if let Some(acc) = &colors {
                check(
                    acc,
                    "COLOR_0",
                    &[DataType::F32, DataType::U8, DataType::U16],
                    &[Dimensions::Vec3, Dimensions::Vec4],
                )?;
            }
            let indices = prim.indices();
            if let Some(acc) = &indices {
                check(
                    acc,
                    "indices",
                    &[DataType::U8, DataType::U16, DataType::U32],
                    &[Dimensions::Scalar],
                )?;
                if acc.count() % 3 != 0 {
                    return Err(bad(format!(
                        "{here}: {} indices, not a multiple of 3",
                        acc.count()
                    )));
                }
            } else if n % 3 != 0 {
                return Err(bad(format!(
                    "{here}: {n} vertices without indices, not a multiple of 3"
                )));
            }
            let base = mesh.positions.len();
            if base + n > u32::MAX as usize {
                return Err(bad("more vertices than u32 indices can address".into()));
            }
            let reader = prim.reader(|b| buffers.get(b.index()).copied().flatten());
            let missing = || bad(format!("{here}: an accessor's data is missing"));
            for (i, p) in reader.read_positions().ok_or_else(missing)?.enumerate() {
                let w = world.transform_point3(glam::DVec3::from_array(p.map(|c| c as f64)));
                let w = w.to_array().map(|c| c as f32);
                if w.iter().any(|c| !c.is_finite()) {
                    return Err(bad(format!(
                        "{here}: vertex {i} has a non-finite position {w:?}"
                    )));
                }
                mesh.positions.push(w);
            }
            match (reader.read_normals(), normal_matrix) {
                (Some(it), Some(nm)) if normals.is_some() => {
                    for v in it {
                        let v = nm * glam::DVec3::from_array(v.map(|c| c as f64));
                        let l = v.length();
                        let ok = l > 0.0 && l.is_finite();
                        mesh.normals.push(if ok {
                            (v / l).to_array().map(|c| c as f32)
                        } else {
                            [0.0, 0.0, 1.0]
                        });
                        has_normal.push(ok);
                    }
                }
                _ => {
                    mesh.normals.extend(std::iter::repeat_n([0.0, 0.0, 1.0], n));
                    has_normal.extend(std::iter::repeat_n(false, n));
                }
            }
            let material = prim.material();
            let factor = material.pbr_metallic_roughness().base_color_factor();
            match reader.read_colors(0) {
                Some(it) if colors.is_some() => mesh.colors.extend(
                    it.into_rgb_f32()
                        .map(|c| [0, 1, 2].map(|k| linear_to_srgb_u8(c[k] * factor[k]))),
                ),
                _ => {
                    let c = if material.index().is_some() {
                        [0, 1, 2].map(|k| linear_to_srgb_u8(factor[k]))
                    } else {
                        comvs_core::data::mesh::DEFAULT_COLOR
                    };
                    mesh.colors.extend(std::iter::repeat_n(c, n));
                }
            }
            if mesh.positions.len() != base + n
                || mesh.normals.len() != base + n
                || mesh.colors.len() != base + n
            {
                return Err(missing());
            }
            let corners: Vec<u32> = match (&indices, reader.read_indices()) {
                (Some(_), Some(it)) => it.into_u32().collect(),
                (Some(_), None) => return Err(missing()),
                (None, _) => (0..n as u32).collect(),
            };
            if let Some(&v) = corners.iter().find(|&&v| v as usize >= n) {
                return Err(bad(format!(
                    "{here}: vertex index {v} out of range ({n} vertices)"
                )));
            }
            mesh.triangles.extend(corners.chunks_exact(3).map(|t| {
                let t = [t[0], t[1], t[2]].map(|v| v + base as u32);
                // A mirroring transform turns counter-clockwise faces clockwise.
                if det < 0.0 { [t[0], t[2], t[1]] } else { t }
            }));
        }
    }
    if has_normal.iter().any(|&h| !h) {
        let mut computed = mesh.clone();
        computed.compute_normals();
        for (i, h) in has_normal.iter().enumerate() {
            if !h {
                mesh.normals[i] = computed.normals[i];
            }
        }
    }
    Ok(mesh)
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
}
