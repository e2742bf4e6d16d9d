//! Triangle meshes: flat arrays with u32 indices, and their PLY file.

use std::io::{BufWriter, Write};
use std::path::Path;

use crate::formats::ply::{self, HeaderElement};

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
