//! Triangle meshes: flat arrays with u32 indices, and their PLY file (written by
//! [`Mesh::write_ply`], read back, with meshes from other tools, by [`Mesh::read_ply`]).

use std::io::{BufWriter, Write};
use std::path::Path;

use crate::formats::ply::{self, Element, HeaderElement, PlyError, PlyFile, Scalar};

/// A triangle mesh with per-vertex normals and colours; triangles are counter-clockwise seen
/// from outside.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    pub colors: Vec<[u8; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// (b − a) × (c − a) of a triangle: its normal scaled by twice its area.
    pub fn triangle_cross(&self, t: &[u32; 3]) -> [f64; 3] {
        let p = t.map(|i| self.positions[i as usize].map(|c| c as f64));
        let u = [p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]];
        let v = [p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]];
        [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ]
    }

    /// Area-weighted vertex normals from the triangles.
    pub fn compute_normals(&mut self) {
        let mut n = vec![[0.0f64; 3]; self.positions.len()];
        for t in &self.triangles {
            let c = self.triangle_cross(t);
            for &i in t {
                for k in 0..3 {
                    n[i as usize][k] += c[k];
                }
            }
        }
        self.normals = n
            .into_iter()
            .map(|v| {
                let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                if l > 0.0 {
                    v.map(|c| (c / l) as f32)
                } else {
                    [0.0, 0.0, 1.0]
                }
            })
            .collect();
    }

    /// Drops vertices no triangle uses, keeping attributes aligned.
    pub fn compact(&mut self) {
        let mut remap = vec![u32::MAX; self.positions.len()];
        let mut next = 0u32;
        for t in &self.triangles {
            for &i in t {
                if remap[i as usize] == u32::MAX {
                    remap[i as usize] = next;
                    next += 1;
                }
            }
        }
        let n = next as usize;
        let mut positions = vec![[0.0; 3]; n];
        let mut colors = vec![[0; 3]; n];
        let mut normals = vec![
            [0.0; 3];
            if self.normals.len() == self.positions.len() {
                n
            } else {
                0
            }
        ];
        for (old, &new) in remap.iter().enumerate() {
            if new == u32::MAX {
                continue;
            }
            positions[new as usize] = self.positions[old];
            if old < self.colors.len() {
                colors[new as usize] = self.colors[old];
            }
            if !normals.is_empty() {
                normals[new as usize] = self.normals[old];
            }
        }
        for t in &mut self.triangles {
            *t = t.map(|i| remap[i as usize]);
        }
        self.positions = positions;
        self.colors = colors;
        self.normals = normals;
    }
}

const MESH_VERTEX_PROPERTIES: [&str; 9] = [
    "float x",
    "float y",
    "float z",
    "float nx",
    "float ny",
    "float nz",
    "uchar red",
    "uchar green",
    "uchar blue",
];

impl Mesh {
    /// Binary PLY of the mesh: vertices with position, normal, colour; faces as u8-counted
    /// u32 lists (`vertex_indices`).
    pub fn write_ply(&self, path: &Path) -> std::io::Result<()> {
        let mut f = BufWriter::new(std::fs::File::create(path)?);
        ply::write_binary_header(
            &mut f,
            Some(ply::COMMENT),
            &[
                HeaderElement {
                    name: "vertex",
                    count: self.positions.len(),
                    properties: &MESH_VERTEX_PROPERTIES,
                },
                HeaderElement {
                    name: "face",
                    count: self.triangles.len(),
                    properties: &["list uchar uint vertex_indices"],
                },
            ],
        )?;
        for i in 0..self.positions.len() {
            let n = self.normals.get(i).copied().unwrap_or([0.0, 0.0, 1.0]);
            for v in self.positions[i].iter().chain(&n) {
                f.write_all(&v.to_le_bytes())?;
            }
            f.write_all(&self.colors.get(i).copied().unwrap_or([200; 3]))?;
        }
        for t in &self.triangles {
            f.write_all(&[3u8])?;
            for i in t {
                f.write_all(&i.to_le_bytes())?;
            }
        }
        f.flush()
    }
}

/// The colour of a vertex whose file gives none.
pub const DEFAULT_COLOR: [u8; 3] = [180, 180, 180];

/// A colour component of type `scalar` as an sRGB byte: integers as stored (u16 scaled down),
/// floats as 0–1.
fn color_byte(v: f64, scalar: Scalar) -> u8 {
    let v = match scalar {
        Scalar::F32 | Scalar::F64 => v * 255.0,
        Scalar::U16 => v / 257.0,
        _ => v,
    };
    if v.is_finite() {
        v.round().clamp(0.0, 255.0) as u8
    } else {
        0
    }
}

/// The first of `names` (each a triple of scalar property names) `el` has all of.
fn scalars_any<const N: usize>(el: &Element, names: &[[&str; N]]) -> Option<[usize; N]> {
    names.iter().find_map(|n| el.scalars(*n))
}

impl Mesh {
    /// Reads a triangle mesh from a PLY file, ascii or binary: what [`Mesh::write_ply`] writes
    /// and the usual meshes of other tools. The `vertex` element needs x, y, z (any scalar
    /// type); nx, ny, nz and red, green, blue (or diffuse_red, …; uchar as stored, ushort
    /// scaled, floats as 0–1) are optional. The `face` element needs a list `vertex_indices`
    /// (or `vertex_index`); polygons with more than three vertices become triangle fans, and
    /// faces with fewer are skipped. Without normals (or with a non-finite one) they are
    /// computed from the triangles; without colours every vertex is [`DEFAULT_COLOR`].
    /// Errors name the file and what is wrong: a missing element or property, a vertex index
    /// out of range, a non-finite coordinate.
    pub fn read_ply(path: &Path) -> Result<Mesh, PlyError> {
        let file = PlyFile::read(path)?;
        let bad = |m: String| PlyError::format(path, m);
        let vertex = file
            .element("vertex")
            .ok_or_else(|| bad("no vertex element".into()))?;
        let xyz = vertex
            .scalars(["x", "y", "z"])
            .ok_or_else(|| bad("the vertex element lacks x, y or z".into()))?;
        let nxyz = vertex.scalars(["nx", "ny", "nz"]);
        let rgb = scalars_any(
            vertex,
            &[
                ["red", "green", "blue"],
                ["diffuse_red", "diffuse_green", "diffuse_blue"],
                ["r", "g", "b"],
            ],
        );
        let rgb_types = rgb.map(|c| c.map(|k| vertex.properties[k].scalar));
        let face = file
            .element("face")
            .ok_or_else(|| bad("no face element (a point cloud, not a mesh?)".into()))?;
        let list = face
            .list("vertex_indices")
            .or_else(|| face.list("vertex_index"))
            .ok_or_else(|| {
                bad("the face element has no list property vertex_indices or vertex_index".into())
            })?;
        let n = vertex.count;
        let mut mesh = Mesh {
            positions: Vec::with_capacity(n),
            normals: Vec::with_capacity(if nxyz.is_some() { n } else { 0 }),
            colors: Vec::with_capacity(n),
            triangles: Vec::with_capacity(face.count),
        };
        file.rows("vertex", |i, r| {
            let v = &r.values;
            let p = xyz.map(|k| v[k] as f32);
            if p.iter().any(|c| !c.is_finite()) {
                return Err(bad(format!(
                    "vertex {i} has a non-finite coordinate {:?}",
                    xyz.map(|k| v[k])
                )));
            }
            mesh.positions.push(p);
            if let Some(k) = nxyz {
                mesh.normals.push(k.map(|k| v[k] as f32));
            }
            mesh.colors.push(match (rgb, rgb_types) {
                (Some(k), Some(t)) => [0, 1, 2].map(|c| color_byte(v[k[c]], t[c])),
                _ => DEFAULT_COLOR,
            });
            Ok(())
        })?;
        file.rows("face", |i, r| {
            let ids = &r.lists[list];
            if ids.len() < 3 {
                return Ok(());
            }
            let index = |k: usize| -> Result<u32, PlyError> {
                let v = ids[k];
                if v >= 0.0 && v < n as f64 && v.fract() == 0.0 {
                    Ok(v as u32)
                } else {
                    Err(bad(format!(
                        "face {i}: vertex index {v} out of range ({n} vertices)"
                    )))
                }
            };
            let first = index(0)?;
            let mut prev = index(1)?;
            for k in 2..ids.len() {
                let next = index(k)?;
                mesh.triangles.push([first, prev, next]);
                prev = next;
            }
            Ok(())
        })?;
        let normals_ok =
            mesh.normals.len() == n && mesh.normals.iter().all(|v| v.iter().all(|c| c.is_finite()));
        if !normals_ok {
            mesh.compute_normals();
        }
        Ok(mesh)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> Mesh {
        let mut m = Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.25],
            ],
            normals: Vec::new(),
            colors: vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [7, 8, 9]],
            triangles: vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]],
        };
        m.compute_normals();
        m
    }

    #[test]
    fn read_ply_gives_back_what_write_ply_wrote() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mesh.ply");
        let m = tetrahedron();
        m.write_ply(&path).unwrap();
        assert_eq!(Mesh::read_ply(&path).unwrap(), m);

        let empty = Mesh::default();
        empty.write_ply(&path).unwrap();
        assert_eq!(Mesh::read_ply(&path).unwrap(), empty);
    }

    #[test]
    fn ascii_polygons_become_fans_and_missing_attributes_are_filled_in() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("quad.ply");
        std::fs::write(
            &path,
            "ply\nformat ascii 1.0\ncomment from another tool\nelement vertex 5\n\
             property double x\nproperty double y\nproperty double z\n\
             element face 2\nproperty list uchar int vertex_index\nend_header\n\
             0 0 0\n1 0 0\n1 1 0\n0 1 0\n0.5 0.5 0\n4 0 1 2 3\n2 0 4\n",
        )
        .unwrap();
        let m = Mesh::read_ply(&path).unwrap();
        assert_eq!(m.positions.len(), 5);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(m.colors, vec![DEFAULT_COLOR; 5]);
        // Normals computed from the (counter-clockwise from +z) triangles.
        for i in 0..4 {
            assert_eq!(m.normals[i], [0.0, 0.0, 1.0], "vertex {i}");
        }

        // diffuse_* colours as uchar, float colours as 0–1, normals kept.
        std::fs::write(
            &path,
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
             property float z\nproperty float nx\nproperty float ny\nproperty float nz\n\
             property uchar diffuse_red\nproperty uchar diffuse_green\nproperty uchar diffuse_blue\n\
             element face 1\nproperty list uchar uint vertex_indices\nend_header\n\
             0 0 0 0 0 -1 1 2 3\n0 1 0 0 0 -1 4 5 6\n1 0 0 0 0 -1 7 8 9\n3 0 1 2\n",
        )
        .unwrap();
        let m = Mesh::read_ply(&path).unwrap();
        assert_eq!(m.colors, vec![[1, 2, 3], [4, 5, 6], [7, 8, 9]]);
        assert_eq!(m.normals, vec![[0.0, 0.0, -1.0]; 3]);
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
        assert_eq!(color_byte(0.5, Scalar::F32), 128);
        assert_eq!(color_byte(65535.0, Scalar::U16), 255);
    }

    #[test]
    fn bad_meshes_are_errors_naming_the_file_and_the_problem() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.ply");
        let header = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n\
                      property float y\nproperty float z\nelement face 1\n\
                      property list uchar int vertex_indices\nend_header\n";
        for (body, expect) in [
            (
                "0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n",
                "vertex index 3 out of range",
            ),
            (
                "0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n",
                "vertex index -1 out of range",
            ),
            (
                "0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n",
                "vertex 1 has a non-finite coordinate",
            ),
        ] {
            std::fs::write(&path, format!("{header}{body}")).unwrap();
            let e = Mesh::read_ply(&path).unwrap_err().to_string();
            assert!(e.contains("bad.ply") && e.contains(expect), "{e}");
        }
        for (text, expect) in [
            (
                "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
                 property float z\nend_header\n0 0 0\n",
                "no face element",
            ),
            (
                "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
                 element face 0\nproperty list uchar int vertex_indices\nend_header\n0 0\n",
                "lacks x, y or z",
            ),
            (
                "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
                 property float z\nelement face 0\nproperty list uchar int corners\nend_header\n0 0 0\n",
                "no list property vertex_indices",
            ),
        ] {
            std::fs::write(&path, text).unwrap();
            let e = Mesh::read_ply(&path).unwrap_err().to_string();
            assert!(e.contains("bad.ply") && e.contains(expect), "{e}");
        }
        let missing = dir.path().join("missing.ply");
        let e = Mesh::read_ply(&missing).unwrap_err().to_string();
        assert!(e.contains("missing.ply"), "{e}");
    }
}
