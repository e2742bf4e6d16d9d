//! Photometric mesh refinement (ARCHITECTURE.md, "Mesh refinement"): the variational
//! refinement of Vu et al. 2012 as `comvs refine-mesh` and the pipeline's `refine` stage run
//! it. `Default` is the documented default.

use serde::{Deserialize, Serialize};

use super::{
    OptionError, Validate, check_max_size, check_non_negative, check_positive, check_range,
};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RefineOptions {
    /// Longer image side of the finest scale, in pixels (the pipeline sets its `max_size`).
    pub max_size: u32,
    /// Image scales, coarse to fine: scale k halves the finest images k times; the
    /// refinement runs at scales − 1, …, 1, 0.
    pub scales: usize,
    /// Gradient steps per scale.
    pub iterations: usize,
    /// Source views per reference view (the best of the view selection): each (reference,
    /// source) pair is one term of the energy.
    pub views_per_pair: usize,
    /// ZNCC window radius in pixels (2 → 5 × 5).
    pub window_radius: u32,
    /// Windows of the reference image whose grey-level variance is below this (grey in
    /// [0, 1]) carry no photometric evidence and are left out.
    pub min_variance: f32,
    /// Trust radius of the first step, in pixels of the current scale: the vertices with
    /// the 90th-percentile photometric gradient move this far along it.
    pub step_px: f64,
    /// The trust radius decays geometrically to this fraction of `step_px` by the last
    /// step of a scale.
    pub final_step_fraction: f64,
    /// Weight of the thin-plate regularity step (the umbrella operator applied twice) per
    /// iteration, 0 to 0.5.
    pub regularity: f64,
    /// A point seen by a source view counts as visible there when it lies within this
    /// fraction of the depth in front of (or behind) the mesh rendered in that view.
    pub occlusion_tolerance: f64,
    /// Remeshing before each scale: edges longer than this many pixels (at that scale, in
    /// the view that sees them sharpest) are split; 0 turns splitting off.
    pub max_edge_px: f64,
    /// … and edges shorter than this are collapsed; 0 turns collapsing off.
    pub min_edge_px: f64,
    /// The longer image side at which `max_edge_px` and `min_edge_px` are counted: 0 for
    /// the refinement's own finest size; a reconstruction sets its matching size, so faces
    /// keep the meshing's size when the refinement looks at larger images.
    #[serde(default)]
    pub edge_size: u32,
    /// Simplify the refined mesh to at most this many faces (0 = no budget).
    pub max_faces: usize,
    /// Before that budget, collapse the refined mesh's edges while the geometric deviation
    /// stays below this fraction of the mesh's extent (as `mesh.simplify_error`); 0 turns it
    /// off.
    #[serde(default = "super::mesh::simplify_error")]
    pub simplify_error: f32,
}

impl Default for RefineOptions {
    fn default() -> Self {
        Self {
            max_size: crate::scene::DEFAULT_MAX_SIZE,
            scales: 2,
            iterations: 20,
            views_per_pair: 2,
            window_radius: 2,
            min_variance: 1e-4,
            step_px: 0.5,
            final_step_fraction: 0.2,
            regularity: 0.05,
            occlusion_tolerance: 0.01,
            max_edge_px: 6.0,
            min_edge_px: 1.0,
            edge_size: 0,
            max_faces: 0,
            simplify_error: super::mesh::SIMPLIFY_ERROR,
        }
    }
}

impl Validate for RefineOptions {
    fn validate(&self) -> Result<(), OptionError> {
        check_max_size("max_size", self.max_size)?;
        check_range("scales", self.scales, 1, 8)?;
        check_range("iterations", self.iterations, 0, 10_000)?;
        check_range("views_per_pair", self.views_per_pair, 1, 32)?;
        check_range("window_radius", self.window_radius, 1, 7)?;
        check_non_negative("min_variance", self.min_variance as f64)?;
        check_positive("step_px", self.step_px)?;
        check_range("final_step_fraction", self.final_step_fraction, 0.001, 1.0)?;
        check_range("regularity", self.regularity, 0.0, 0.5)?;
        check_range("occlusion_tolerance", self.occlusion_tolerance, 0.0, 1.0)?;
        check_non_negative("max_edge_px", self.max_edge_px)?;
        check_non_negative("min_edge_px", self.min_edge_px)?;
        if self.max_edge_px > 0.0 && self.min_edge_px * 2.0 > self.max_edge_px {
            return Err(OptionError::new(
                "min_edge_px",
                format!(
                    "must be at most half of max_edge_px ({}), got {} (a split edge would \
                     be collapsed again)",
                    self.max_edge_px, self.min_edge_px
                ),
            ));
        }
        if self.edge_size != 0 {
            check_max_size("edge_size", self.edge_size)?;
        }
        check_range("simplify_error", self.simplify_error, 0.0, 0.1)?;
        check_range("max_faces", self.max_faces, 0, 1_000_000_000)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_nonsense_is_named() {
        RefineOptions::default().validate().unwrap();
        for (bad, key) in [
            ("scales=0", "scales"),
            ("regularity=0.9", "regularity"),
            ("step_px=0", "step_px"),
            ("min_edge_px=4", "min_edge_px"),
            ("window_radius=0", "window_radius"),
        ] {
            let o: RefineOptions =
                super::super::overrides::apply_strings(&RefineOptions::default(), &[bad.into()])
                    .unwrap();
            assert_eq!(o.validate().unwrap_err().key, key, "{bad}");
        }
    }
}
