//! What `metrics.json` of a training run records (the trainer's figures as serde types):
//! the loss and PSNR curve, phase timings, held-out scores, the initialisation, each
//! densification step and each PatchMatch round of mutual supervision.

use comvs_core::options::{InitMethod, TrainOptions};
use serde::{Deserialize, Serialize};

use super::densify::DensifyCounts;
use super::init::InitStats;

/// One PatchMatch round of mutual supervision, as metrics.json records it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RefineRound {
    /// The round ran after this iteration; its target supervises from the next one on.
    pub iteration: u32,
    pub seconds: f64,
    pub views: usize,
    /// Pixels the renders seeded (opacity ≥ 0.5) and pixels kept as the target.
    pub pixels_seeded: usize,
    pub pixels_kept: usize,
    /// Mean relative change of the target depth against the previous round, over the pixels
    /// both have (absent for the first round).
    pub target_change: Option<f64>,
}

/// One logged point of the training curves.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CurvePoint {
    pub iteration: u32,
    pub splats: usize,
    pub l1: f64,
    pub dssim: f64,
    pub depth: f64,
    pub depth_normal: f64,
    pub flatten: f64,
    pub multiview_geometric: f64,
    pub multiview_photometric: f64,
    /// The weighted total of the terms in use.
    pub total: f64,
    /// PSNR of the training views over the interval.
    pub train_psnr: f64,
}

/// Seconds of one timed iteration, phase by phase (each phase waited for).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct PhaseSeconds {
    pub render: f64,
    pub losses: f64,
    pub backward: f64,
    pub optimizer: f64,
}

/// Device time of one kernel in a timed iteration (means over the timed iterations), when
/// the device was profiling (`Gpu::profile_kernels`, the training benchmark's
/// `--profile-kernels`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct KernelSeconds {
    pub kernel: String,
    pub passes: f64,
    pub seconds: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct HeldOut {
    pub name: String,
    pub psnr: f64,
    pub ssim: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainMetrics {
    pub adapter: String,
    pub iterations: u32,
    pub resumed_from: Option<u32>,
    pub init: Option<InitStatsRecord>,
    pub train_views: usize,
    pub held_out_views: usize,
    pub width: u32,
    pub height: u32,
    pub splats: usize,
    pub curve: Vec<CurvePoint>,
    pub densify: Vec<DensifyRecord>,
    pub held_out: Vec<HeldOut>,
    /// Mean held-out PSNR of the initial Gaussians (before any iteration).
    pub held_out_psnr_initial: f64,
    /// (iteration, mean held-out PSNR) every `eval_every` iterations.
    pub held_out_curve: Vec<(u32, f64)>,
    pub held_out_psnr: f64,
    pub held_out_ssim: f64,
    /// Wall time of every call that trained this model (a resumed run adds its own).
    pub seconds: f64,
    /// Wall time per iteration of the last call that ran iterations, over those it ran.
    pub seconds_per_iteration: f64,
    /// Means over the timed iterations (one per `log_every`).
    pub phase_seconds: PhaseSeconds,
    /// The same iterations kernel by kernel, longest first; empty unless profiling.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub kernel_seconds: Vec<KernelSeconds>,
    pub densify_seconds: f64,
    /// The largest sum of the buffers this trainer allocated (state and one render).
    pub peak_device_bytes: u64,
    /// Views whose renders, between two sync points, needed more intersection slots than
    /// their capacity (those renders dropped their farthest Gaussians; the capacity was then
    /// grown). 0 in a healthy run.
    #[serde(default)]
    pub intersection_overflows: u64,
    /// The trained background colour.
    pub background: [f32; 3],
    /// The PatchMatch rounds of mutual supervision.
    #[serde(default)]
    pub refinement: Vec<RefineRound>,
    pub options: TrainOptions,
}

impl TrainMetrics {
    /// The one-line summary `comvs train` prints.
    pub fn summary(&self) -> String {
        let rounds = match self.refinement.last() {
            None => String::new(),
            Some(last) => format!(
                "; {} PatchMatch rounds ({:.1} s), last target {} pixels",
                self.refinement.len(),
                self.refinement.iter().map(|r| r.seconds).sum::<f64>(),
                last.pixels_kept
            ),
        };
        format!(
            "{} iterations on {} views at {}x{} in {:.1} s ({:.3} s per iteration on {}), {} splats; held-out PSNR {:.2} dB, SSIM {:.3} over {} views{rounds}",
            self.iterations,
            self.train_views,
            self.width,
            self.height,
            self.seconds,
            self.seconds_per_iteration,
            self.adapter,
            self.splats,
            self.held_out_psnr,
            self.held_out_ssim,
            self.held_out_views
        )
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct InitStatsRecord {
    pub method: InitMethod,
    pub points_in: usize,
    pub splats: usize,
    pub thinning_voxel: Option<f32>,
    /// A training pixel's footprint at the median point, with `init_footprint` > 0.
    #[serde(default)]
    pub pixel_footprint: Option<f32>,
    pub median_scale: f32,
}

impl From<InitStats> for InitStatsRecord {
    fn from(s: InitStats) -> Self {
        Self {
            method: s.method,
            points_in: s.points_in,
            splats: s.splats,
            thinning_voxel: s.thinning_voxel,
            pixel_footprint: s.pixel_footprint,
            median_scale: s.median_scale,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DensifyRecord {
    pub iteration: u32,
    pub cloned: usize,
    pub split: usize,
    /// Of `split`, those chosen by the absolute gradient alone (absent in metrics written
    /// before it was kept).
    #[serde(default)]
    pub split_abs: usize,
    pub pruned: usize,
    pub over_budget: usize,
    pub after: usize,
}

impl DensifyRecord {
    pub(super) fn new(iteration: u32, c: DensifyCounts) -> Self {
        Self {
            iteration,
            cloned: c.cloned,
            split: c.split,
            split_abs: c.split_abs,
            pruned: c.pruned,
            over_budget: c.over_budget,
            after: c.after,
        }
    }
}
