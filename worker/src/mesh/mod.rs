//! Surface extraction: Delaunay tetrahedralization of the fused samples, visibility graph cut,
//! cleaning. The mesh is flat arrays with u32 indices.

pub mod clean;
pub mod delaunay;
pub mod graphcut;
pub mod grid;
pub mod maxflow;
pub mod run;
pub mod thin;
pub mod tsdf;

use std::hash::{BuildHasherDefault, DefaultHasher};

/// A hash map with a fixed hasher: its iteration order, which some steps follow, is then the
/// same on every run (std's default hasher is seeded per process, which made meshes differ
/// between runs on the same input).
pub type FixedMap<K, V> = std::collections::HashMap<K, V, BuildHasherDefault<DefaultHasher>>;
/// A hash set with a fixed hasher (see [`FixedMap`]).
pub type FixedSet<K> = std::collections::HashSet<K, BuildHasherDefault<DefaultHasher>>;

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
