//! PatchMatch, filtering and fusion parameters. `Default` is the paper preset
//! (ARCHITECTURE.md, "MVS").

use serde::{Deserialize, Serialize};

use super::{
    OptionError, Validate, check_max_size, check_non_negative, check_positive, check_range,
};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatchMatchOptions {
    /// Longer image side in pixels (paper: 1600).
    pub max_size: u32,
    /// Source views per reference view (paper: ≤ 8; the kernel supports at most 8).
    pub max_source_views: usize,
    /// Views averaged by the best-k cost aggregation.
    pub top_k: u32,
    /// Coarse-to-fine sub-levels below full resolution (paper: 2).
    pub sub_levels: u32,
    /// Red–black iterations per level (paper: 4).
    pub iterations: u32,
    /// Iterations with the geometric-consistency term at full resolution (paper: 2).
    pub geometric_iterations: u32,
    /// Iterations of seeded refinement (mutual supervision).
    pub seeded_iterations: u32,
    /// Bilateral weights exp(−r²/2σs² − ΔI²/2σc²) over grey in [0, 1].
    pub sigma_spatial: f32,
    pub sigma_color: f32,
    /// Cost of an out-of-image, degenerate or untextured match (1 − NCC scale).
    pub bad_cost: f32,
    /// Geometric term: cost += weight · min(max_px, forward–backward reprojection error).
    pub geom_weight: f32,
    pub geom_max_px: f32,
    /// Initial perturbation scale of random refinement; halves every iteration.
    pub perturbation: f32,
    /// Depth range margin around the sparse points' depths (factor on 1st/99th percentile).
    pub depth_margin: f32,
    pub seed: u32,
    pub filter: FilterOptions,
    pub fusion: FusionOptions,
}

/// Post-processing of the depth maps (the paper's "remove speckles, fill small gaps,
/// adjust-filter").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FilterOptions {
    /// Keep pixels with cost ≤ this (1 − NCC; paper: 0.9).
    pub max_cost: f32,
    /// Multi-view consistency: a neighbour agrees when the reprojection error, relative depth
    /// difference and normal angle are all within these.
    pub max_reprojection_px: f32,
    pub max_relative_depth: f32,
    pub max_normal_deg: f32,
    /// Pixels need this many agreeing source views.
    pub min_consistent_views: u32,
    /// Connected regions (4-neighbours within `max_relative_depth` · 2) smaller than this
    /// fraction of the image are speckles and removed.
    pub speckle_fraction: f32,
    /// Holes of invalid pixels with at least this many of their 8 neighbours valid are filled.
    pub fill_min_neighbours: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FusionOptions {
    /// Points need this many agreeing views, the reference included (paper: 3).
    pub min_views: u32,
    pub max_reprojection_px: f32,
    pub max_relative_depth: f32,
    pub max_normal_deg: f32,
}

impl Default for PatchMatchOptions {
    fn default() -> Self {
        Self::paper()
    }
}

impl PatchMatchOptions {
    pub fn paper() -> Self {
        Self {
            max_size: 1600,
            max_source_views: 8,
            top_k: 3,
            sub_levels: 2,
            iterations: 4,
            geometric_iterations: 2,
            seeded_iterations: 2,
            sigma_spatial: 3.0,
            sigma_color: 0.1,
            bad_cost: 1.2,
            geom_weight: 0.1,
            geom_max_px: 4.0,
            perturbation: 0.1,
            depth_margin: 1.25,
            seed: 1,
            filter: FilterOptions {
                max_cost: 0.9,
                max_reprojection_px: 2.0,
                max_relative_depth: 0.01,
                max_normal_deg: 25.0,
                min_consistent_views: 2,
                speckle_fraction: 0.0005,
                fill_min_neighbours: 6,
            },
            fusion: FusionOptions {
                min_views: 3,
                max_reprojection_px: 2.0,
                max_relative_depth: 0.01,
                max_normal_deg: 25.0,
            },
        }
    }

    /// For small machines: smaller images, one sub-level, fewer iterations.
    pub fn fast() -> Self {
        Self {
            max_size: 640,
            max_source_views: 6,
            sub_levels: 1,
            iterations: 3,
            geometric_iterations: 1,
            ..Self::paper()
        }
    }

    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(Self::paper()),
            // The quick preset trains less; its MVS is the fast one.
            "fast" | "quick" => Some(Self::fast()),
            _ => None,
        }
    }

    /// Applies `KEY=VALUE` overrides (KEY a field path such as `iterations` or
    /// `filter.max_cost`) and validates the result.
    pub fn with_overrides(&self, overrides: &[String]) -> Result<Self, OptionError> {
        let opts: Self = super::overrides::apply_strings(self, overrides)?;
        opts.validate()?;
        Ok(opts)
    }
}

/// The most source views the PatchMatch kernel takes (WGSL `MAX_SOURCES`).
pub const MAX_SOURCE_VIEWS: usize = 8;

impl Validate for PatchMatchOptions {
    fn validate(&self) -> Result<(), OptionError> {
        check_max_size("max_size", self.max_size)?;
        check_range(
            "max_source_views",
            self.max_source_views,
            1,
            MAX_SOURCE_VIEWS,
        )?;
        check_range("top_k", self.top_k, 1, self.max_source_views as u32)?;
        check_range("sub_levels", self.sub_levels, 0, 4)?;
        check_range("iterations", self.iterations, 1, 100)?;
        check_range("geometric_iterations", self.geometric_iterations, 0, 100)?;
        check_range("seeded_iterations", self.seeded_iterations, 0, 100)?;
        check_positive("sigma_spatial", self.sigma_spatial as f64)?;
        check_positive("sigma_color", self.sigma_color as f64)?;
        check_range("bad_cost", self.bad_cost, f32::MIN_POSITIVE, 2.0)?;
        check_non_negative("geom_weight", self.geom_weight as f64)?;
        check_positive("geom_max_px", self.geom_max_px as f64)?;
        check_range("perturbation", self.perturbation, 0.0, 1.0)?;
        check_range("depth_margin", self.depth_margin, 1.0, 100.0)?;
        self.filter.validate().map_err(|e| e.within("filter"))?;
        self.fusion.validate().map_err(|e| e.within("fusion"))
    }
}

impl Validate for FilterOptions {
    fn validate(&self) -> Result<(), OptionError> {
        check_range("max_cost", self.max_cost, 0.0, 2.0)?;
        check_positive("max_reprojection_px", self.max_reprojection_px as f64)?;
        check_range(
            "max_relative_depth",
            self.max_relative_depth,
            f32::MIN_POSITIVE,
            1.0,
        )?;
        check_range(
            "max_normal_deg",
            self.max_normal_deg,
            f32::MIN_POSITIVE,
            180.0,
        )?;
        check_range(
            "min_consistent_views",
            self.min_consistent_views,
            0,
            MAX_SOURCE_VIEWS as u32,
        )?;
        check_range("speckle_fraction", self.speckle_fraction, 0.0, 1.0)?;
        // 9 of 8 neighbours: never, i.e. no hole filling.
        check_range("fill_min_neighbours", self.fill_min_neighbours, 1, 9)
    }
}

impl Validate for FusionOptions {
    fn validate(&self) -> Result<(), OptionError> {
        check_range("min_views", self.min_views, 1, 1000)?;
        check_positive("max_reprojection_px", self.max_reprojection_px as f64)?;
        check_range(
            "max_relative_depth",
            self.max_relative_depth,
            f32::MIN_POSITIVE,
            1.0,
        )?;
        check_range(
            "max_normal_deg",
            self.max_normal_deg,
            f32::MIN_POSITIVE,
            180.0,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_patch_nested_fields_and_reject_unknown_ones() {
        let o = PatchMatchOptions::paper()
            .with_overrides(&["iterations=6".into(), "filter.max_cost=0.8".into()])
            .unwrap();
        assert_eq!((o.iterations, o.filter.max_cost), (6, 0.8));
        let e = PatchMatchOptions::paper()
            .with_overrides(&["nope=1".into()])
            .unwrap_err();
        assert!(e.message.contains("unknown option"), "{e}");
        for (bad, key) in [
            ("iterations=0", "iterations"),
            ("iterations=1000000000000", "iterations"),
            ("iterations", "iterations"),
            ("filter.max_cost=-1", "filter.max_cost"),
            ("fusion.min_views=0", "fusion.min_views"),
            ("sigma_color=0", "sigma_color"),
            ("top_k=9", "top_k"),
            ("max_size=-5", "max_size"),
        ] {
            let e = PatchMatchOptions::paper()
                .with_overrides(&[bad.into()])
                .unwrap_err();
            assert_eq!(e.key, key, "{bad}: {e}");
        }
    }

    #[test]
    fn presets_are_valid() {
        PatchMatchOptions::paper().validate().unwrap();
        PatchMatchOptions::fast().validate().unwrap();
    }
}
