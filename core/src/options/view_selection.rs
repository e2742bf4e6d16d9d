//! Source-view selection parameters (ARCHITECTURE.md, "Source views"): `Default` is the
//! documented rule (TopK 8, Φ ≥ 0.01, triangulation angle 3°–60° around 12°, PGSR's baseline
//! range 0.01–1.5 of the scene depth).

use serde::{Deserialize, Serialize};

use super::{OptionError, Validate, check_non_negative, check_positive, check_range};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewSelectionOptions {
    /// TopK: PatchMatch uses up to 8 source views.
    pub max_source_views: usize,
    /// τ: minimum score Φ.
    pub min_score: f64,
    pub min_shared_points: usize,
    pub min_angle_deg: f64,
    pub max_angle_deg: f64,
    pub best_angle_deg: f64,
    /// Width of the angle weight below / above the best angle.
    pub angle_sigma_low_deg: f64,
    pub angle_sigma_high_deg: f64,
    /// Baseline relative to the depth of the shared points.
    pub min_baseline_ratio: f64,
    pub max_baseline_ratio: f64,
}

impl Default for ViewSelectionOptions {
    fn default() -> Self {
        Self {
            max_source_views: 8,
            min_score: 0.01,
            min_shared_points: 5,
            min_angle_deg: 3.0,
            max_angle_deg: 60.0,
            best_angle_deg: 12.0,
            angle_sigma_low_deg: 5.0,
            angle_sigma_high_deg: 20.0,
            min_baseline_ratio: 0.01,
            max_baseline_ratio: 1.5,
        }
    }
}

impl Validate for ViewSelectionOptions {
    fn validate(&self) -> Result<(), OptionError> {
        check_range("max_source_views", self.max_source_views, 1, 64)?;
        check_non_negative("min_score", self.min_score)?;
        check_range("min_angle_deg", self.min_angle_deg, 0.0, 180.0)?;
        check_range(
            "max_angle_deg",
            self.max_angle_deg,
            self.min_angle_deg,
            180.0,
        )?;
        check_range(
            "best_angle_deg",
            self.best_angle_deg,
            self.min_angle_deg,
            self.max_angle_deg,
        )?;
        check_positive("angle_sigma_low_deg", self.angle_sigma_low_deg)?;
        check_positive("angle_sigma_high_deg", self.angle_sigma_high_deg)?;
        check_non_negative("min_baseline_ratio", self.min_baseline_ratio)?;
        if self.max_baseline_ratio.is_nan() || self.max_baseline_ratio <= self.min_baseline_ratio {
            return Err(OptionError::new(
                "max_baseline_ratio",
                format!(
                    "must be greater than min_baseline_ratio ({}), got {}",
                    self.min_baseline_ratio, self.max_baseline_ratio
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_nonsense_is_named() {
        ViewSelectionOptions::default().validate().unwrap();
        let mut o = ViewSelectionOptions {
            max_source_views: 0,
            ..Default::default()
        };
        assert_eq!(o.validate().unwrap_err().key, "max_source_views");
        o.max_source_views = 8;
        o.max_angle_deg = 1.0;
        assert_eq!(o.validate().unwrap_err().key, "max_angle_deg");
    }
}
