//! Capture summaries: `comvs inspect --json` output (exit status 0 or 2).
//! Field names are a contract with users' scripts: add fields, never rename them.

use serde::Serialize;

use crate::scene::{ModelFormat, ProblemReport, SceneBounds};

/// Summary of a valid capture, as printed by `comvs inspect --json`.
#[derive(Debug, Clone, Serialize)]
pub struct CaptureSummary {
    pub root: String,
    pub format: ModelFormat,
    pub cameras: usize,
    pub images: usize,
    pub points3d: usize,
    /// Image files under the capture that the model does not name, skipped (relative paths).
    pub unused_images: Vec<String>,
    pub mean_track_length: f64,
    /// The `--max-size` the view sizes were computed for.
    pub max_size: u32,
    pub scene_bounds: SceneBounds,
    /// How source views were chosen: `covisibility` (sparse points) or `frustum_overlap`.
    pub view_selection: String,
    pub views: Vec<ViewSummary>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ViewSummary {
    pub id: u32,
    pub name: String,
    /// `[width, height]` after undistortion and resizing to `max_size`.
    pub size: [u32; 2],
    /// Names of the chosen source views, best first.
    pub source_views: Vec<String>,
    /// The selection score of each source view, same order.
    pub source_scores: Vec<f64>,
}

/// Report of an invalid capture, as printed by `comvs inspect --json` (exit status 2).
#[derive(Debug, Clone, Serialize)]
pub struct InvalidCapture {
    pub root: String,
    pub problems: Vec<ProblemReport>,
}
