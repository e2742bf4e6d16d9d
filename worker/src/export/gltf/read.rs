//! The glb reader: the default scene's triangles with the node transforms applied, colours
//! back to sRGB bytes; and the inverse of the writer's up rotation.

use std::path::{Path, PathBuf};

use gltf::json;

use comvs_core::data::Mesh;

use super::{linear_to_srgb_u8, up_to_y};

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
