//! What a refinement reports in `metrics.json`: per scale the energy per step, remeshing and
//! time; before and after counts; timings; peak memory.

use comvs_core::options::RefineOptions;
use serde::Serialize;

use super::remesh::RemeshStats;

#[derive(Debug, Clone, Serialize)]
pub struct ScaleMetrics {
    pub scale: usize,
    /// The first view's size at this scale.
    pub width: u32,
    pub height: u32,
    pub remesh: RemeshStats,
    pub vertices: usize,
    pub faces: usize,
    /// Mean 1 − ZNCC over the valid windows before each step.
    pub energy: Vec<f64>,
    /// Valid windows before each step.
    pub windows: Vec<usize>,
    /// Trust radius of each step, pixels.
    pub step_px: Vec<f64>,
    pub seconds: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct RefineMetrics {
    pub vertices_before: usize,
    pub faces_before: usize,
    pub vertices_after: usize,
    pub faces_after: usize,
    pub views: usize,
    pub pairs: usize,
    /// Mean 1 − ZNCC at the finest scale before and after.
    pub energy_before: f64,
    pub energy_after: f64,
    pub scales: Vec<ScaleMetrics>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub simplify: Option<crate::mesh::simplify::SimplifyStats>,
    pub manifold_problems: usize,
    /// Where the per-pixel lookups ran: `cpu` (threads) or the GPU adapter's name.
    pub device: String,
    pub options: RefineOptions,
    pub timings: RefineTimings,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct RefineTimings {
    pub load_s: f64,
    pub refine_s: f64,
    pub write_s: f64,
    pub total_s: f64,
    pub peak_memory_bytes: u64,
}

impl RefineMetrics {
    pub fn summary(&self) -> String {
        let line = format!(
            "refined {} → {} faces over {} views ({} pairs): 1 − ZNCC {:.4} → {:.4} in {:.1} s",
            self.faces_before,
            self.faces_after,
            self.views,
            self.pairs,
            self.energy_before,
            self.energy_after,
            self.timings.total_s
        );
        // The faces after are the simplified mesh's: say so.
        crate::mesh::simplify::SimplifyStats::append_to(line, self.simplify.as_ref())
    }
}
