//! Every option of the pipeline, in one place without a GPU dependency, so the CLI,
//! `comvs submit` (before it uploads), the server (at job creation) and the worker check the
//! same rules the same way.
//!
//! Each options struct has a `Default` that is the documented default (the paper's value
//! where the paper gives one), deserialises from JSON, takes `KEY=VALUE` overrides
//! ([`overrides`]) and has a [`Validate`] impl that names the key and the allowed range, as
//! COLMAP's `Check()` does. [`PipelineOptions`] gathers them under the job-option keys
//! (`preset`, `max_size`, `mvs.*`, `train.*`, `mesh.*`).

pub mod mesh;
pub mod overrides;
pub mod patchmatch;
pub mod pipeline;
pub mod refine;
pub mod train;
pub mod view_selection;

pub use mesh::{CleanOptions, GraphCutOptions, MeshMethod, MeshOptions, TsdfOptions};
pub use patchmatch::{FilterOptions, FusionOptions, PatchMatchOptions};
pub use pipeline::{Method, OPTION_KEYS, PRESETS, PipelineOptions};
pub use refine::RefineOptions;
pub use train::{InitMethod, RefineRounds, TrainOptions};
pub use view_selection::ViewSelectionOptions;

use std::fmt::Display;

/// A rejected option: its key (a dotted path such as `mvs.filter.max_cost`) and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("option {key}: {message}")]
pub struct OptionError {
    pub key: String,
    pub message: String,
}

impl OptionError {
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            message: message.into(),
        }
    }

    /// The same error for the options nested under `prefix` (`graphcut` → `mesh.graphcut`).
    pub fn within(mut self, prefix: &str) -> Self {
        self.key = format!("{prefix}.{}", self.key);
        self
    }
}

/// Checks options before any work starts.
pub trait Validate {
    fn validate(&self) -> Result<(), OptionError>;
}

/// `key` must lie in `[lo, hi]` (NaN never does).
pub fn check_range<T: PartialOrd + Display + Copy>(
    key: &str,
    value: T,
    lo: T,
    hi: T,
) -> Result<(), OptionError> {
    if value >= lo && value <= hi {
        Ok(())
    } else {
        Err(OptionError::new(
            key,
            format!("must be in [{lo}, {hi}], got {value}"),
        ))
    }
}

/// `key` must be finite and greater than zero.
pub fn check_positive(key: &str, value: f64) -> Result<(), OptionError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(OptionError::new(
            key,
            format!("must be a finite number > 0, got {value}"),
        ))
    }
}

/// `key` must be finite and at least zero.
pub fn check_non_negative(key: &str, value: f64) -> Result<(), OptionError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(OptionError::new(
            key,
            format!("must be a finite number ≥ 0, got {value}"),
        ))
    }
}

/// Longer image side limits: the paper's 1600 is the default; 16 is the smallest that still
/// makes a pyramid level, 16384 beyond any capture we expect.
pub const MAX_SIZE_RANGE: (u32, u32) = (16, 16_384);

pub fn check_max_size(key: &str, max_size: u32) -> Result<(), OptionError> {
    check_range(key, max_size, MAX_SIZE_RANGE.0, MAX_SIZE_RANGE.1)
}
