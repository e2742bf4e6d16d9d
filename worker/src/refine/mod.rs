//! Photometric mesh refinement (ARCHITECTURE.md, "Mesh refinement"): the variational
//! method of Vu et al. 2012 moves a mesh's vertices along the gradient of a multi-view
//! ZNCC photo-consistency, with a thin-plate regularity term, coarse to fine over image
//! scales, remeshing between scales. `comvs refine-mesh` and the pipeline's `refine` stage
//! run [`run::refine_files`].
//!
//! - [`raster`] — the mesh's depth rendering per view (visibility);
//! - [`photo`] — the photometric energy of a view pair and its vertex gradient;
//! - [`gpu`] — the rendering and the per-pixel lookup as WGSL kernels (their CPU twins in
//!   `raster` and `photo`);
//! - [`regularity`] — the thin-plate step;
//! - [`remesh`] — edge splits and collapses by projected size;
//! - [`run`] — views, pairs, the coarse-to-fine loop, metrics and files.

pub mod gpu;
pub mod metrics;
pub mod photo;
pub mod raster;
pub mod regularity;
pub mod remesh;
pub mod run;
pub mod views;

use comvs_core::data::Mesh;
use comvs_core::geometry::Vec3;

/// The mesh being refined: positions in f64 (the gradient steps are small), colours and
/// counter-clockwise triangles.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Surface {
    pub positions: Vec<Vec3>,
    pub colors: Vec<[u8; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

impl Surface {
    pub fn from_mesh(mesh: &Mesh) -> Self {
        let mut colors = mesh.colors.clone();
        colors.resize(mesh.positions.len(), [180, 180, 180]);
        Self {
            positions: mesh.positions.iter().map(|p| p.map(|c| c as f64)).collect(),
            colors,
            triangles: mesh.triangles.clone(),
        }
    }

    pub fn to_mesh(&self) -> Mesh {
        let mut m = Mesh {
            positions: self.positions.iter().map(|p| p.map(|c| c as f32)).collect(),
            normals: Vec::new(),
            colors: self.colors.clone(),
            triangles: self.triangles.clone(),
        };
        m.compute_normals();
        m
    }

    /// Drops vertices no triangle uses.
    pub fn compact(&mut self) {
        let mut remap = vec![u32::MAX; self.positions.len()];
        let mut positions = Vec::new();
        let mut colors = Vec::new();
        for t in &mut self.triangles {
            for v in t.iter_mut() {
                if remap[*v as usize] == u32::MAX {
                    remap[*v as usize] = positions.len() as u32;
                    positions.push(self.positions[*v as usize]);
                    colors.push(self.colors[*v as usize]);
                }
                *v = remap[*v as usize];
            }
        }
        self.positions = positions;
        self.colors = colors;
    }
}

/// The unit octahedron, outward-facing, uniform `grey`: the tests' start for spheres.
#[cfg(test)]
pub(crate) fn octahedron(grey: u8) -> Surface {
    Surface {
        positions: vec![
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ],
        colors: vec![[grey, grey, grey]; 6],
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
    }
}
