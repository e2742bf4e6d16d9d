//! The MVS stage end to end: load views, PatchMatch, filter, fuse, write files and metrics.
//!
//! Writes into `out`:
//! - `depth/NAME.{depth,normal,conf}.pfm` per view (NAME without extension; see
//!   [`comvs_core::data::depth_map`] for the conventions), filtered;
//! - `fused.ply`, `fused.ply.vis`, `fused.ply.conf` (see [`comvs_core::data::point_cloud`]);
//! - `colmap/` — a COLMAP dense workspace of the same data;
//! - `metrics.json` — [`MvsMetrics`].

use std::path::Path;
use std::time::Instant;

use comvs_core::data::{DepthMap, PointCloud, view_file_stem};
use comvs_core::options::{PatchMatchOptions, Validate, ViewSelectionOptions};
use comvs_core::scene::Capture;
use serde::{Deserialize, Serialize};
use tracing::info;

use super::filter::{FilterStats, filter_maps};
use super::fusion::fuse;
use super::patchmatch::{MvsError, MvsStage, PatchMatch, Progress};
use super::view_selection::select_source_views;
use crate::export::colmap_workspace;
use crate::gpu::Gpu;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StepTimes {
    pub view_selection_s: f64,
    pub load_s: f64,
    pub patchmatch_s: f64,
    pub filter_s: f64,
    pub fusion_s: f64,
    pub write_s: f64,
    pub total_s: f64,
    /// PatchMatch seconds per processed view.
    pub per_view_s: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MvsMetrics {
    pub adapter: String,
    pub views: usize,
    pub views_skipped: Vec<String>,
    pub view_selection: String,
    pub timings: StepTimes,
    pub pixels_total: usize,
    pub pixels_kept: usize,
    pub pixels_kept_fraction: f64,
    pub points_fused: usize,
    pub mean_views_per_point: f64,
    pub per_view: Vec<ViewMetrics>,
    pub options: PatchMatchOptions,
}

impl MvsMetrics {
    /// The one-line summary `comvs mvs` and `comvs reconstruct` print.
    pub fn summary(&self) -> String {
        format!(
            "{} views ({} skipped) in {:.1} s ({:.2} s per view on {}), {:.1}% of pixels kept, {} points fused",
            self.views,
            self.views_skipped.len(),
            self.timings.total_s,
            self.timings.per_view_s,
            self.adapter,
            100.0 * self.pixels_kept_fraction,
            self.points_fused
        )
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ViewMetrics {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub source_views: Vec<String>,
    pub depth_range: (f32, f32),
    pub filter: FilterStats,
}

/// The MVS result in memory, for later stages.
pub struct MvsOutput {
    pub maps: Vec<Option<DepthMap>>,
    pub cloud: PointCloud,
    pub metrics: MvsMetrics,
}

pub fn run(
    gpu: &Gpu,
    capture: &Capture,
    opts: &PatchMatchOptions,
    out: &Path,
    progress: Progress,
) -> Result<MvsOutput, MvsError> {
    opts.validate()?;
    let io = |e: std::io::Error| MvsError::Io(format!("{}: {e}", out.display()));
    std::fs::create_dir_all(out.join("depth")).map_err(io)?;
    let t0 = Instant::now();

    let geometries = capture.views(opts.max_size);
    let selection_options = ViewSelectionOptions {
        max_source_views: opts.max_source_views,
        ..Default::default()
    };
    selection_options.validate()?;
    let selection = select_source_views(capture, &geometries, &selection_options);
    let t_sel = t0.elapsed().as_secs_f64();

    let pm = PatchMatch::new(gpu)?;
    let t = Instant::now();
    let views = pm.prepare(capture, &selection, opts, progress)?;
    let t_load = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let mut maps = pm.run(&views, opts, progress)?;
    let t_pm = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let sources: Vec<Vec<usize>> = views.iter().map(|v| v.sources.clone()).collect();
    let masks: Vec<Option<Vec<u8>>> = views.iter().map(|v| v.mask.clone()).collect();
    let ranges: Vec<(f32, f32)> = views.iter().map(|v| v.depth_range).collect();
    let stats = filter_maps(
        &mut maps,
        &geometries,
        &sources,
        &masks,
        &ranges,
        &opts.filter,
    );
    let t_filter = t.elapsed().as_secs_f64();

    progress(MvsStage::Fusion, 0, 1);
    let t = Instant::now();
    let rgb: Vec<&[u8]> = views.iter().map(|v| &v.rgb[..]).collect();
    let cloud = fuse(&maps, &geometries, &rgb, &sources, &opts.fusion);
    let t_fuse = t.elapsed().as_secs_f64();
    progress(MvsStage::Fusion, 1, 1);

    let t = Instant::now();
    for (v, m) in views.iter().zip(&maps) {
        if let Some(m) = m {
            m.write_pfm(&out.join("depth"), &view_file_stem(&v.name))
                .map_err(io)?;
        }
    }
    cloud.write_fused(&out.join("fused.ply")).map_err(io)?;
    let ws: Vec<colmap_workspace::WorkspaceView> = views
        .iter()
        .zip(&maps)
        .map(|(v, m)| {
            let image = &capture.images[v.index];
            colmap_workspace::WorkspaceView {
                image_id: image.id,
                camera_id: capture.cameras[image.camera].id,
                name: &v.name,
                geometry: &v.geometry,
                rgb: &v.rgb,
                depth: m.as_ref(),
                sources: &v.sources,
            }
        })
        .collect();
    colmap_workspace::write(&out.join("colmap"), &ws, &cloud).map_err(io)?;
    let t_write = t.elapsed().as_secs_f64();

    let processed = maps.iter().filter(|m| m.is_some()).count();
    let pixels_total: usize = stats.iter().map(|s| s.pixels).sum();
    let pixels_kept: usize = stats.iter().map(|s| s.kept).sum();
    let metrics = MvsMetrics {
        adapter: gpu.adapter.name.clone(),
        views: views.len(),
        views_skipped: views
            .iter()
            .zip(&maps)
            .filter(|(_, m)| m.is_none())
            .map(|(v, _)| v.name.clone())
            .collect(),
        view_selection: selection.method.name().into(),
        timings: StepTimes {
            view_selection_s: t_sel,
            load_s: t_load,
            patchmatch_s: t_pm,
            filter_s: t_filter,
            fusion_s: t_fuse,
            write_s: t_write,
            total_s: t0.elapsed().as_secs_f64(),
            per_view_s: t_pm / processed.max(1) as f64,
        },
        pixels_total,
        pixels_kept,
        pixels_kept_fraction: pixels_kept as f64 / pixels_total.max(1) as f64,
        points_fused: cloud.len(),
        mean_views_per_point: cloud.visibility.iter().map(Vec::len).sum::<usize>() as f64
            / cloud.len().max(1) as f64,
        per_view: views
            .iter()
            .zip(&stats)
            .map(|(v, s)| ViewMetrics {
                name: v.name.clone(),
                width: v.geometry.width,
                height: v.geometry.height,
                source_views: v.sources.iter().map(|&s| views[s].name.clone()).collect(),
                depth_range: v.depth_range,
                filter: *s,
            })
            .collect(),
        options: opts.clone(),
    };
    std::fs::write(
        out.join("metrics.json"),
        serde_json::to_string_pretty(&metrics).expect("json"),
    )
    .map_err(io)?;
    info!(
        points = cloud.len(),
        seconds = metrics.timings.total_s,
        "MVS done"
    );
    Ok(MvsOutput {
        maps,
        cloud,
        metrics,
    })
}
