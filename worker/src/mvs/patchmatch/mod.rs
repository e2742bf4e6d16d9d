//! PatchMatch multi-view stereo on the GPU (ARCHITECTURE.md, "MVS"): per view a depth + normal +
//! cost map, coarse-to-fine with red–black propagation and random refinement, then
//! geometric-consistency iterations using the other views' maps.
//!
//! Two entry points:
//! - [`PatchMatch::run`]: cold start from random planes (MVS initialisation);
//! - [`PatchMatch::refine`]: seeded from given depth + normal maps (the Gaussians' renders in
//!   mutual supervision); only invalid seed pixels are re-randomised, and only the geometric
//!   iterations run, at full resolution.

pub mod cpu;
pub mod gpu;
mod seed;

pub use seed::{DeviceSeed, check_support};
use seed::{planes_of, source_depth_of};

/// Where a geometric pass's starting planes and its sources' depths come from.
#[derive(Clone, Copy)]
enum Seeds<'a> {
    /// Host maps (the cold run's photometric maps), uploaded view by view as needed.
    Host(&'a [Option<DepthMap>]),
    /// Seeds on the device (refinement), copied.
    Device(&'a [Option<DeviceSeed>]),
}

use comvs_core::data::DepthMap;
use comvs_core::options::{OptionError, PatchMatchOptions, Validate};
use comvs_core::scene::{Capture, Intrinsics, LoadError, ViewGeometry};
use tracing::{debug, warn};

use self::gpu::{
    FLAG_GEOMETRIC, LevelInputs, LevelState, PatchMatchKernels, SourceCamera, level_intrinsics,
    source_camera,
};
use super::pyramid::{ImagePyramid, PyramidKernels};
use super::view_selection::{self, ViewSelection};
use crate::gpu::{Gpu, GpuBuffer, GpuError};

#[derive(Debug, thiserror::Error)]
pub enum MvsError {
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    Load(#[from] LoadError),
    #[error("seed for view {view}: {message}")]
    Seed { view: String, message: String },
    #[error(transparent)]
    Options(#[from] OptionError),
    #[error("cannot write output: {0}")]
    Io(String),
}

/// One view ready for PatchMatch: its pixels on the GPU as a grey pyramid, its geometry at the
/// working resolution, its source views and depth range.
pub struct MvsView {
    pub index: usize,
    pub name: String,
    pub geometry: ViewGeometry,
    pub sources: Vec<usize>,
    pub depth_range: (f32, f32),
    pub pyramid: ImagePyramid,
    /// RGB8 at the working resolution (for colouring fused points).
    pub rgb: Vec<u8>,
    pub mask: Option<Vec<u8>>,
}

/// Stages reported to the progress callback.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MvsStage {
    Load,
    Photometric,
    Geometric,
    Refine,
    Fusion,
}

pub type Progress<'a> = &'a mut dyn FnMut(MvsStage, usize, usize);

pub struct PatchMatch<'g> {
    gpu: &'g Gpu,
    kernels: PatchMatchKernels,
    pyramid: PyramidKernels,
}

impl<'g> PatchMatch<'g> {
    pub fn new(gpu: &'g Gpu) -> Result<Self, GpuError> {
        Ok(Self {
            gpu,
            kernels: PatchMatchKernels::new(gpu)?,
            pyramid: PyramidKernels::new(gpu)?,
        })
    }

    /// Loads every view, builds its pyramid and assigns source views and a depth range.
    pub fn prepare(
        &self,
        capture: &Capture,
        selection: &ViewSelection,
        opts: &PatchMatchOptions,
        progress: Progress,
    ) -> Result<Vec<MvsView>, MvsError> {
        opts.validate()?;
        let geometries = capture.views(opts.max_size);
        let ranges = depth_ranges(capture, &geometries, opts.depth_margin as f64);
        let mut out = Vec::with_capacity(geometries.len());
        for (i, g) in geometries.iter().enumerate() {
            progress(MvsStage::Load, i, geometries.len());
            let view = capture.load_view(i, opts.max_size)?;
            let pyramid = ImagePyramid::build(
                self.gpu,
                &self.pyramid,
                &view.rgb,
                (g.width, g.height),
                opts.sub_levels as usize + 1,
            )?;
            let sources: Vec<usize> = selection.sources[i]
                .iter()
                .take(opts.max_source_views)
                .map(|s| s.index)
                .collect();
            out.push(MvsView {
                index: i,
                name: view.name,
                geometry: *g,
                sources,
                depth_range: ranges[i],
                pyramid,
                rgb: view.rgb,
                mask: view.mask,
            });
        }
        progress(MvsStage::Load, geometries.len(), geometries.len());
        Ok(out)
    }

    /// A view from pixels already in memory (synthetic scenes, tests, tools).
    #[allow(clippy::too_many_arguments)]
    pub fn view_from_pixels(
        &self,
        index: usize,
        name: &str,
        geometry: ViewGeometry,
        rgb: Vec<u8>,
        sources: Vec<usize>,
        depth_range: (f32, f32),
        opts: &PatchMatchOptions,
    ) -> Result<MvsView, MvsError> {
        let pyramid = ImagePyramid::build(
            self.gpu,
            &self.pyramid,
            &rgb,
            (geometry.width, geometry.height),
            opts.sub_levels as usize + 1,
        )?;
        Ok(MvsView {
            index,
            name: name.to_owned(),
            geometry,
            sources,
            depth_range,
            pyramid,
            rgb,
            mask: None,
        })
    }

    /// Cold PatchMatch over all views: photometric coarse-to-fine, then geometric iterations.
    /// Views without source views are skipped with a warning (`None`).
    pub fn run(
        &self,
        views: &[MvsView],
        opts: &PatchMatchOptions,
        progress: Progress,
    ) -> Result<Vec<Option<DepthMap>>, MvsError> {
        opts.validate()?;
        let photometric = each_view(views, MvsStage::Photometric, progress, |_, v| {
            self.photometric(views, v, opts).map(Some)
        })?;
        if opts.geometric_iterations == 0 {
            return Ok(photometric);
        }
        each_view(
            views,
            MvsStage::Geometric,
            progress,
            |i, _| match &photometric[i] {
                Some(_) => self
                    .geometric(
                        views,
                        i,
                        Seeds::Host(&photometric),
                        opts,
                        opts.geometric_iterations,
                        opts.iterations,
                    )
                    .map(Some),
                None => Ok(None),
            },
        )
    }

    /// Seeded refinement (mutual supervision): starts from `seeds` (index-aligned with
    /// `views`; `None` leaves a view out: it is not refined and supports no other view), keeps
    /// the seeded planes (depth > 0, unit normal facing the camera, depth inside the view's
    /// depth range), re-randomises only unseeded pixels and runs `seeded_iterations`
    /// geometric iterations against the other views' seeds. A seed pixel supports the other
    /// views' geometric term where its `cost` is ≤ `filter.max_cost`: the cost says how far
    /// the seed can be trusted (a rendered seed: from its opacity). Returns the refined maps;
    /// [`DepthMap::confidence`] gives the confidence.
    pub fn refine(
        &self,
        views: &[MvsView],
        seeds: &[Option<DepthMap>],
        opts: &PatchMatchOptions,
        progress: Progress,
    ) -> Result<Vec<Option<DepthMap>>, MvsError> {
        opts.validate()?;
        if seeds.len() != views.len() {
            return Err(MvsError::Seed {
                view: "(all)".into(),
                message: format!("{} seed maps for {} views", seeds.len(), views.len()),
            });
        }
        for (v, s) in views.iter().zip(seeds) {
            if let Some(s) = s {
                check_seed(v, s)?;
            }
        }
        let seeded = seeds
            .iter()
            .flatten()
            .any(|s| s.depth.iter().any(|&d| d > 0.0));
        let supporting = seeds.iter().flatten().any(|s| {
            s.depth
                .iter()
                .zip(&s.cost)
                .any(|(&d, &c)| d > 0.0 && c <= opts.filter.max_cost)
        });
        check_support(seeded, supporting, seeds.iter().flatten().count(), opts)?;
        let on_device = seeds
            .iter()
            .map(|s| {
                s.as_ref()
                    .map(|s| DeviceSeed::upload(self.gpu, s, opts.filter.max_cost))
                    .transpose()
            })
            .collect::<Result<Vec<_>, _>>()?;
        self.refine_seeded(views, &on_device, opts, progress)
    }

    /// [`PatchMatch::refine`] from seeds already on the device (mutual supervision makes them
    /// where the Gaussians' renders lie: `crate::mutual`). The seeds are not checked here:
    /// their maker keeps [`PatchMatch::refine`]'s rules, and [`check_support`] is its caller's.
    pub fn refine_seeded(
        &self,
        views: &[MvsView],
        seeds: &[Option<DeviceSeed>],
        opts: &PatchMatchOptions,
        progress: Progress,
    ) -> Result<Vec<Option<DepthMap>>, MvsError> {
        opts.validate()?;
        if seeds.len() != views.len() {
            return Err(MvsError::Seed {
                view: "(all)".into(),
                message: format!("{} seed maps for {} views", seeds.len(), views.len()),
            });
        }
        for (v, s) in views.iter().zip(seeds) {
            if let Some(s) = s {
                s.check_size(v)?;
            }
        }
        let mut out = Vec::with_capacity(views.len());
        for (i, v) in views.iter().enumerate() {
            progress(MvsStage::Refine, i, views.len());
            if seeds[i].is_none() {
                out.push(None);
                continue;
            }
            if v.sources.is_empty() {
                warn!(view = %v.name, "no valid source views: not refined");
                out.push(None);
                continue;
            }
            out.push(Some(self.geometric(
                views,
                i,
                Seeds::Device(seeds),
                opts,
                opts.seeded_iterations.max(1),
                opts.iterations,
            )?));
        }
        progress(MvsStage::Refine, views.len(), views.len());
        Ok(out)
    }

    /// Source cameras and concatenated source images of `v` at `level`.
    fn sources_at(
        &self,
        views: &[MvsView],
        v: &MvsView,
        level: usize,
    ) -> Result<(GpuBuffer<SourceCamera>, GpuBuffer<f32>), GpuError> {
        let mut cams = Vec::with_capacity(v.sources.len());
        let mut offset = 0u32;
        for &s in &v.sources {
            let sv = &views[s];
            let size = sv.pyramid.sizes[level];
            let k = level_intrinsics(&sv.geometry.intrinsics, level as u32);
            cams.push(source_camera(&v.geometry, &sv.geometry, &k, size, offset));
            offset += size.0 * size.1;
        }
        let images = self
            .gpu
            .storage::<f32>("patchmatch source images", offset as usize)?;
        let mut enc = self.gpu.device.create_command_encoder(&Default::default());
        for (&s, cam) in v.sources.iter().zip(&cams) {
            let src = &views[s].pyramid.levels[level];
            enc.copy_buffer_to_buffer(
                &src.buffer,
                0,
                &images.buffer,
                cam.size[2] as u64 * 4,
                src.size_bytes(),
            );
        }
        self.gpu.queue.submit([enc.finish()]);
        Ok((self.gpu.upload("patchmatch sources", &cams)?, images))
    }

    fn photometric(
        &self,
        views: &[MvsView],
        v: &MvsView,
        opts: &PatchMatchOptions,
    ) -> Result<DepthMap, MvsError> {
        let gpu = self.gpu;
        let no_depths = gpu.storage::<f32>("no source depths", 1)?;
        let coarsest = v.pyramid.levels.len() - 1;
        let mut state: Option<(LevelState, (u32, u32), Intrinsics)> = None;
        for level in (0..=coarsest).rev() {
            let size = v.pyramid.sizes[level];
            let k = level_intrinsics(&v.geometry.intrinsics, level as u32);
            let (sources, src_images) = self.sources_at(views, v, level)?;
            let n = (size.0 * size.1) as usize;
            let next = LevelState {
                planes: gpu.upload("planes", &vec![[0.0, 0.0, 0.0, -1.0f32]; n])?,
                costs: gpu.storage::<f32>("costs", n)?,
            };
            let inputs = LevelInputs {
                size,
                k,
                ref_image: &v.pyramid.levels[level],
                sources: &sources,
                n_src: v.sources.len() as u32,
                src_images: &src_images,
                src_depths: &no_depths,
                depth_range: v.depth_range,
            };
            let mut enc = gpu.device.create_command_encoder(&Default::default());
            if let Some((coarse, coarse_size, coarse_k)) = &state {
                self.kernels.upsample(
                    gpu,
                    &mut enc,
                    &coarse.planes,
                    *coarse_size,
                    coarse_k,
                    &next.planes,
                    size,
                    &k,
                )?;
            }
            self.kernels.init(gpu, &mut enc, opts, &inputs, &next, 0)?;
            self.kernels
                .iterate(gpu, &mut enc, opts, &inputs, &next, opts.iterations, 0, 0)?;
            gpu.queue.submit([enc.finish()]);
            debug!(view = %v.name, level, width = size.0, height = size.1, "photometric level submitted");
            state = Some((next, size, k));
        }
        let (final_state, size, _) = state.expect("at least one level");
        read_map(gpu, &final_state, size)
    }

    /// Geometric iterations at full resolution for view `i`, starting from its seed in
    /// `seeds`, against the other views' seeds (their depths concatenated like the source
    /// images; none where a source has no seed).
    fn geometric(
        &self,
        views: &[MvsView],
        i: usize,
        seeds: Seeds<'_>,
        opts: &PatchMatchOptions,
        iterations: u32,
        first_iteration: u32,
    ) -> Result<DepthMap, MvsError> {
        let gpu = self.gpu;
        let v = &views[i];
        let (sources, src_images) = self.sources_at(views, v, 0)?;
        let size = (v.geometry.width, v.geometry.height);
        let n = v.geometry.pixels();
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        let (state, src_depths) = match seeds {
            Seeds::Host(maps) => {
                let start = maps[i].as_ref().expect("a seeded view");
                let mut depths = Vec::new();
                for &s in &v.sources {
                    match &maps[s] {
                        Some(m) => depths.extend(source_depth_of(m, opts.filter.max_cost)),
                        None => depths.extend(std::iter::repeat_n(0.0, views[s].geometry.pixels())),
                    }
                }
                let state = LevelState {
                    planes: gpu.upload("planes", &planes_of(start))?,
                    costs: gpu.storage::<f32>("costs", n)?,
                };
                (state, gpu.upload("source depths", &depths)?)
            }
            Seeds::Device(on_device) => {
                let start = on_device[i].as_ref().expect("a seeded view");
                let total: usize = v.sources.iter().map(|&s| views[s].geometry.pixels()).sum();
                let src_depths = gpu.storage::<f32>("source depths", total)?;
                let state = LevelState {
                    planes: gpu.storage::<[f32; 4]>("planes", n)?,
                    costs: gpu.storage::<f32>("costs", n)?,
                };
                enc.copy_buffer_to_buffer(
                    &start.planes.buffer,
                    0,
                    &state.planes.buffer,
                    0,
                    state.planes.size_bytes(),
                );
                let mut offset = 0u64;
                for &s in &v.sources {
                    let bytes = views[s].geometry.pixels() as u64 * 4;
                    if let Some(seed) = &on_device[s] {
                        enc.copy_buffer_to_buffer(
                            &seed.source_depth.buffer,
                            0,
                            &src_depths.buffer,
                            offset,
                            bytes,
                        );
                    }
                    offset += bytes;
                }
                (state, src_depths)
            }
        };
        let inputs = LevelInputs {
            size,
            k: v.geometry.intrinsics,
            ref_image: &v.pyramid.levels[0],
            sources: &sources,
            n_src: v.sources.len() as u32,
            src_images: &src_images,
            src_depths: &src_depths,
            depth_range: v.depth_range,
        };
        self.kernels
            .init(gpu, &mut enc, opts, &inputs, &state, FLAG_GEOMETRIC)?;
        self.kernels.iterate(
            gpu,
            &mut enc,
            opts,
            &inputs,
            &state,
            iterations,
            first_iteration,
            FLAG_GEOMETRIC,
        )?;
        gpu.queue.submit([enc.finish()]);
        read_map(gpu, &state, size)
    }
}

/// Runs `f` on every view that has source views, reporting `stage` progress; the others are
/// skipped (`None`), with a warning the first time a run meets them.
fn each_view(
    views: &[MvsView],
    stage: MvsStage,
    progress: Progress,
    mut f: impl FnMut(usize, &MvsView) -> Result<Option<DepthMap>, MvsError>,
) -> Result<Vec<Option<DepthMap>>, MvsError> {
    let mut out = Vec::with_capacity(views.len());
    for (i, v) in views.iter().enumerate() {
        progress(stage, i, views.len());
        if v.sources.is_empty() {
            if stage != MvsStage::Geometric {
                warn!(view = %v.name, "no valid source views: skipped");
            }
            out.push(None);
            continue;
        }
        out.push(f(i, v)?);
    }
    progress(stage, views.len(), views.len());
    Ok(out)
}

/// Reads planes and costs back (one stall per view, at the end of its iterations).
fn read_map(gpu: &Gpu, state: &LevelState, size: (u32, u32)) -> Result<DepthMap, MvsError> {
    let planes = gpu.read_back(&state.planes)?;
    let costs = gpu.read_back(&state.costs)?;
    Ok(DepthMap {
        width: size.0,
        height: size.1,
        depth: planes
            .iter()
            .map(|p| if p[3] > 0.0 { p[3] } else { 0.0 })
            .collect(),
        normal: planes
            .iter()
            .map(|p| {
                if p[3] > 0.0 {
                    [p[0], p[1], p[2]]
                } else {
                    [0.0; 3]
                }
            })
            .collect(),
        cost: costs,
    })
}

fn check_seed(v: &MvsView, s: &DepthMap) -> Result<(), MvsError> {
    let bad = |message: String| MvsError::Seed {
        view: v.name.clone(),
        message,
    };
    let (w, h) = (v.geometry.width, v.geometry.height);
    if (s.width, s.height) != (w, h)
        || s.depth.len() != (w * h) as usize
        || s.normal.len() != s.depth.len()
        || s.cost.len() != s.depth.len()
    {
        return Err(bad(format!(
            "seed is {}x{} ({} depths, {} normals, {} costs), the view is {w}x{h}",
            s.width,
            s.height,
            s.depth.len(),
            s.normal.len(),
            s.cost.len()
        )));
    }
    let at = |i: usize| (i as u32 % w, i as u32 / w);
    let (lo, hi) = v.depth_range;
    for (i, (&d, n)) in s.depth.iter().zip(&s.normal).enumerate() {
        let (x, y) = at(i);
        if d.is_nan() {
            return Err(bad(format!("depth is NaN at pixel ({x}, {y})")));
        }
        if !(0.0..=f32::MAX).contains(&d) {
            return Err(bad(format!(
                "depth {d} at pixel ({x}, {y}) is not a depth (>= 0, 0 = no seed)"
            )));
        }
        if n.iter().any(|c| !c.is_finite()) {
            return Err(bad(format!("normal is not finite at pixel ({x}, {y})")));
        }
        if d == 0.0 {
            continue;
        }
        if d < lo || d > hi {
            return Err(bad(format!(
                "depth {d} at pixel ({x}, {y}) is outside the view's depth range [{lo}, {hi}] \
                 (leave such pixels unseeded: depth 0)"
            )));
        }
        let len2 = n[0] * n[0] + n[1] * n[1] + n[2] * n[2];
        if (len2 - 1.0).abs() >= 1e-3 {
            return Err(bad(format!(
                "normal at pixel ({x}, {y}) has length {:.4}, not 1 (normalise rendered normals)",
                len2.sqrt()
            )));
        }
        if !s.cost[i].is_finite() || s.cost[i] < 0.0 {
            return Err(bad(format!(
                "cost {} at pixel ({x}, {y}) is not in [0, 2]",
                s.cost[i]
            )));
        }
    }
    Ok(())
}

/// Per-view depth range: the 1st–99th percentile of the sparse points' depths it observes,
/// widened by `margin`; without enough points, the frustum estimate of view selection.
pub fn depth_ranges(capture: &Capture, views: &[ViewGeometry], margin: f64) -> Vec<(f32, f32)> {
    let mut per_view: Vec<Vec<f64>> = vec![Vec::new(); views.len()];
    for p in &capture.points {
        for &v in &p.views {
            let z = views[v as usize].pose.to_camera(p.xyz)[2];
            if z > 0.0 {
                per_view[v as usize].push(z);
            }
        }
    }
    let fallback = view_selection::depth_ranges(views);
    per_view
        .into_iter()
        .zip(fallback)
        .map(|(mut d, fb)| {
            if d.len() < 10 {
                return (fb.0 as f32, fb.1 as f32);
            }
            d.sort_by(f64::total_cmp);
            let q = |f: f64| d[((d.len() - 1) as f64 * f).round() as usize];
            ((q(0.01) / margin) as f32, (q(0.99) * margin) as f32)
        })
        .collect()
}
