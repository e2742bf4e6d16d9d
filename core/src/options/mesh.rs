//! Meshing parameters (ARCHITECTURE.md, "Meshing"): thinning, the visibility graph cut, the
//! TSDF baseline and cleaning. `Default` is the documented default.

use serde::{Deserialize, Serialize};

use super::{
    OptionError, Validate, check_max_size, check_non_negative, check_positive, check_range,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeshMethod {
    Graphcut,
    Tsdf,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshOptions {
    pub method: MeshMethod,
    /// Resolution the points were computed at (for the thinning's pixel test).
    pub max_size: u32,
    /// Thinning: merge points within this many pixels and relative depth in all their views.
    pub merge_px: f64,
    pub merge_relative_depth: f64,
    pub graphcut: GraphCutOptions,
    pub tsdf: TsdfOptions,
    pub clean: CleanOptions,
    /// Face budget: after cleaning, a mesh with more triangles is simplified to at most this
    /// many (meshoptimizer's quadric simplifier, colours weighted so they are kept); 0 sets no
    /// budget.
    #[serde(default)]
    pub max_faces: usize,
    /// After cleaning (before `max_faces`), collapse edges while the geometric deviation
    /// stays below this fraction of the mesh's extent (meshoptimizer's error; colours do not
    /// count); 0 turns it off. In a reconstruction with the refinement, which remeshes, the
    /// refinement's `refine.simplify_error` applies to the published mesh instead.
    #[serde(default = "simplify_error")]
    pub simplify_error: f32,
    /// The full method's final points: refine the trained model's rendered depth with one
    /// seeded PatchMatch round (as a mutual-supervision round) and fuse the pixels it is
    /// confident of, instead of fusing the renders as they are. On by default: on bunny the
    /// renders fused as they are lose accuracy (README, "The full method").
    #[serde(default = "yes")]
    pub fuse_patchmatch: bool,
    /// The full method's final points also take the MVS stage's fused points (with
    /// `init=mvs`): the Gaussians add surface, MVS's photometrically checked points stay.
    /// On by default.
    #[serde(default = "yes")]
    pub fuse_mvs_points: bool,
    /// The full method's fuse stage keeps only pixels inside the capture's masks, as MVS
    /// does. Off (the default), the masks confine MVS and the mutual-supervision targets
    /// to the object, and the trained model (fitted to every pixel) fills the rest of the
    /// observed surface, such as the ground an object stands on, where MVS left it
    /// empty. On bunny that took recall from 0.64 to 0.91 (README, "The full method");
    /// on monastery, whose masks cover all geometry, the mesh is the same either way.
    /// `true` keeps the result inside the masks.
    #[serde(default)]
    pub fuse_masks: bool,
    /// With the MVS points in (`fuse_mvs_points`), fuse the renders only where the MVS
    /// stage's depth maps have no depth: the Gaussians fill MVS's holes and add no second,
    /// slightly different copy of the surface MVS has, whose rays the graph cut also carves
    /// with. On by default: on monastery the second copy cost a quarter of the Chamfer
    /// distance (README, "The full method").
    #[serde(default = "yes")]
    pub fuse_fill_only: bool,
    /// With `fuse_patchmatch`, the fuse stage keeps the refined pixels whose confidence
    /// (1 − PatchMatch's cost) exceeds this, before the MVS filter (whose `max_cost` applies
    /// too). 0.7 is the paper's threshold for the L_pm targets.
    #[serde(default = "fuse_min_confidence")]
    pub fuse_min_confidence: f32,
}

fn yes() -> bool {
    true
}

/// The default error bound of the simplification (a fraction of the mesh's extent).
pub fn simplify_error() -> f32 {
    SIMPLIFY_ERROR
}

/// 0.05 % of the extent (meshoptimizer's scale: the bounding box's longest side), 0.09
/// units on monastery, half the evaluator's point spacing: there a fifth of the faces for
/// +0.1 % Chamfer, on bunny a third for +1.3 % (README, "Compact meshes").
pub const SIMPLIFY_ERROR: f32 = 5e-4;

fn fuse_min_confidence() -> f32 {
    0.7
}

impl Default for MeshOptions {
    fn default() -> Self {
        Self {
            method: MeshMethod::Graphcut,
            max_size: crate::scene::DEFAULT_MAX_SIZE,
            merge_px: 2.0,
            merge_relative_depth: 0.01,
            graphcut: GraphCutOptions::default(),
            tsdf: TsdfOptions::default(),
            clean: CleanOptions::default(),
            max_faces: 0,
            simplify_error: SIMPLIFY_ERROR,
            fuse_patchmatch: true,
            fuse_mvs_points: true,
            fuse_masks: false,
            fuse_fill_only: true,
            fuse_min_confidence: fuse_min_confidence(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraphCutOptions {
    /// σ = this × the median edge length of the tetrahedralization.
    pub sigma_factor: f64,
    /// Visibility weight per ray.
    pub alpha: f32,
    /// Surface-quality weight λ per facet.
    pub lambda: f32,
    /// Upper bound on tetrahedra walked per ray (guards against degenerate loops).
    pub max_walk: usize,
}

impl Default for GraphCutOptions {
    fn default() -> Self {
        Self {
            sigma_factor: 1.0,
            alpha: 1.0,
            lambda: 0.5,
            max_walk: 100_000,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TsdfOptions {
    /// Voxel edge in scene units; 0 = the scene's median pixel footprint × 2.
    pub voxel_size: f64,
    /// Truncation in voxels.
    pub truncation_voxels: f64,
    /// Observations a voxel needs before it is meshed.
    pub min_weight: f32,
}

impl Default for TsdfOptions {
    fn default() -> Self {
        Self {
            voxel_size: 0.0,
            truncation_voxels: 4.0,
            min_weight: 1.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CleanOptions {
    /// Faces whose centroid or an edge midpoint is farther than this × the samples' median
    /// spacing (nearest-neighbour distance) from every input sample are removed: they span
    /// space no sample supports (bridges across occlusions, hull faces). The samples are the
    /// fused points before thinning, so a supported face has samples all over it. 0 turns
    /// the test off. Applies when the input samples are known (graph cut).
    pub support_factor: f32,
    /// Faces with an edge longer than this × the 95th-percentile edge length are removed
    /// (a safety net behind the support test; COLMAP's `max_side_length_factor` is 25 too).
    pub long_edge_factor: f32,
    /// Components with fewer faces than this fraction of the largest one are removed.
    pub min_component_fraction: f32,
    /// Boundary loops with at most this many edges are filled.
    pub max_hole_edges: usize,
    /// Taubin smoothing iterations (λ = 0.5, μ = −0.53).
    pub smoothing_iterations: usize,
}

impl Default for CleanOptions {
    fn default() -> Self {
        Self {
            support_factor: 8.0,
            long_edge_factor: 25.0,
            min_component_fraction: 0.0005,
            max_hole_edges: 20,
            smoothing_iterations: 2,
        }
    }
}

impl Validate for MeshOptions {
    fn validate(&self) -> Result<(), OptionError> {
        check_max_size("max_size", self.max_size)?;
        check_non_negative("merge_px", self.merge_px)?;
        check_range("merge_relative_depth", self.merge_relative_depth, 0.0, 1.0)?;
        self.graphcut.validate().map_err(|e| e.within("graphcut"))?;
        self.tsdf.validate().map_err(|e| e.within("tsdf"))?;
        self.clean.validate().map_err(|e| e.within("clean"))?;
        check_range("fuse_min_confidence", self.fuse_min_confidence, 0.0, 0.999)?;
        check_range("simplify_error", self.simplify_error, 0.0, 0.1)?;
        check_range("max_faces", self.max_faces, 0, 1_000_000_000)
    }
}

impl Validate for GraphCutOptions {
    fn validate(&self) -> Result<(), OptionError> {
        check_positive("sigma_factor", self.sigma_factor)?;
        check_positive("alpha", self.alpha as f64)?;
        check_non_negative("lambda", self.lambda as f64)?;
        check_range("max_walk", self.max_walk, 1, 100_000_000)
    }
}

impl Validate for TsdfOptions {
    fn validate(&self) -> Result<(), OptionError> {
        check_non_negative("voxel_size", self.voxel_size)?;
        check_range("truncation_voxels", self.truncation_voxels, 0.5, 100.0)?;
        check_non_negative("min_weight", self.min_weight as f64)
    }
}

impl Validate for CleanOptions {
    fn validate(&self) -> Result<(), OptionError> {
        check_non_negative("support_factor", self.support_factor as f64)?;
        check_positive("long_edge_factor", self.long_edge_factor as f64)?;
        check_range(
            "min_component_fraction",
            self.min_component_fraction,
            0.0,
            1.0,
        )?;
        check_range("max_hole_edges", self.max_hole_edges, 0, 100_000)?;
        check_range("smoothing_iterations", self.smoothing_iterations, 0, 1000)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_nonsense_is_named() {
        MeshOptions::default().validate().unwrap();
        for (bad, key) in [
            ("graphcut.alpha=0", "graphcut.alpha"),
            ("clean.long_edge_factor=-1", "clean.long_edge_factor"),
            ("tsdf.truncation_voxels=0", "tsdf.truncation_voxels"),
            ("merge_relative_depth=2", "merge_relative_depth"),
            ("max_size=8", "max_size"),
            ("max_faces=2000000000", "max_faces"),
            ("fuse_min_confidence=1", "fuse_min_confidence"),
            ("simplify_error=-0.001", "simplify_error"),
            ("simplify_error=0.5", "simplify_error"),
        ] {
            let o: MeshOptions =
                super::super::overrides::apply_strings(&MeshOptions::default(), &[bad.into()])
                    .unwrap();
            assert_eq!(o.validate().unwrap_err().key, key, "{bad}");
        }
        let o: MeshOptions = super::super::overrides::apply_strings(
            &MeshOptions::default(),
            &[
                "max_faces=200000".into(),
                "fuse_patchmatch=false".into(),
                "fuse_mvs_points=false".into(),
                "fuse_masks=true".into(),
                "fuse_fill_only=false".into(),
                "fuse_min_confidence=0.1".into(),
                "simplify_error=0".into(),
            ],
        )
        .unwrap();
        assert_eq!(o.max_faces, 200_000);
        assert_eq!(o.fuse_min_confidence, 0.1);
        assert_eq!(o.simplify_error, 0.0);
        assert_eq!(MeshOptions::default().simplify_error, SIMPLIFY_ERROR);
        assert!(!o.fuse_patchmatch && !o.fuse_mvs_points && o.fuse_masks && !o.fuse_fill_only);
        let d = MeshOptions::default();
        assert!(d.fuse_patchmatch && d.fuse_mvs_points && !d.fuse_masks && d.fuse_fill_only);
        o.validate().unwrap();
    }
}
