//! The planar Gaussian trainer (ARCHITECTURE.md, "Planar Gaussians"), GPU-resident:
//!
//! - the training images are uploaded once, as RGBA8 words (4 bytes a pixel, not f32), with
//!   each view's L_dn edge weights; every `test_every`-th image by name is held out (LLFF);
//! - [`train`] is the schedule: per iteration, one step (`train_step.rs`: render one training
//!   view in shuffled order, record the loss kernels into the upstream gradient, run the
//!   rasterizer's backward into pooled buffers, add the flattening term and the densification
//!   statistics, step the Adam kernel), then as the options say densification or an opacity
//!   reset, a curve point, a held-out score, a PatchMatch round and a checkpoint — each a
//!   method of the run's state, [`Run`];
//! - sync points, all documented: the loss scalars every `log_every` iterations, read with
//!   the intersection counts the loop's renders needed (4 bytes a view: the renders are
//!   bounded by per-view capacities, [`ViewCapacities`], and read no count back; a view's
//!   first render is exact, one 4-byte read-back); a timed iteration (one in `log_every`)
//!   waits for its phases one by one to split the time; the whole state at each
//!   densification step, opacity reset and checkpoint; each PatchMatch round (its seed counts
//!   and the refined maps: the renders seed it on the device); the
//!   held-out renders.
//!
//! Outputs (in the stage's folder): `splats.ply` (3DGS PLY), `metrics.json`, `renders/` (for
//! each held-out view NAME: `NAME.png`, `NAME.depth.pfm`, `NAME.normal.pfm`) and, every
//! `checkpoint_every` iterations, `checkpoint/` that a later run continues from.

use std::path::{Path, PathBuf};
use std::time::Instant;

use comvs_core::data::PointCloud;
use comvs_core::options::TrainOptions;
use comvs_core::random::Rng;
use comvs_core::scene::{Capture, LoadError, ViewGeometry};
use tracing::{debug, info};

pub use super::checkpoint::has_checkpoint;
use super::checkpoint::{CheckpointHeader, Target, read_checkpoint, read_target, write_checkpoint};
use super::densify::{HostState, StatsKernel, densify, reset_opacity};
use super::device_state::DeviceState;
use super::gaussians::{Gaussians, stride};
use super::held_out::{mean_psnr, score_held_out};
use super::init::{InitError, initial_gaussians};
use super::losses::{LossKernels, LossScratch, LossValues, TermWeights};
pub use super::mutual::{DepthRefiner, RefineError, Refined, RenderedGeometry};
use super::optimizer::GpuAdam;
use super::render::{Accumulation, OUT_STRIDE, Rasterizer, RenderOptions, ViewCapacities};
pub use super::train_metrics::{
    CurvePoint, DensifyRecord, HeldOut, InitStatsRecord, KernelSeconds, PhaseSeconds, RefineRound,
    TrainMetrics,
};
use super::train_views::border_colour;
pub use super::train_views::{TrainView, held_out, scene_extent, upload_views};
use crate::gpu::{Gpu, GpuBuffer, GpuError};

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    Load(#[from] LoadError),
    #[error(transparent)]
    Init(#[from] InitError),
    #[error("the capture has no view to train on ({0})")]
    NoViews(String),
    #[error("checkpoint {}: {message}", path.display())]
    Checkpoint { path: PathBuf, message: String },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The PatchMatch half of mutual supervision failed.
    #[error("PatchMatch round after iteration {iteration}: {source}")]
    Refine {
        iteration: u32,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl TrainError {
    /// Whether the input (capture, points, checkpoint) is at fault.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            TrainError::Load(_)
                | TrainError::Init(_)
                | TrainError::NoViews(_)
                | TrainError::Checkpoint { .. }
        )
    }
}

pub(super) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |source| TrainError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Where a run starts from.
pub enum Start<'a> {
    /// Fresh Gaussians by `options.init`, from these fused points for MVS.
    Init(Option<&'a PointCloud>),
    /// A checkpoint folder written by an earlier run.
    Resume(&'a Path),
}

/// What a finished run hands on.
pub struct TrainOutput {
    pub gaussians: Gaussians,
    pub metrics: TrainMetrics,
}

/// Trains planar Gaussians on `capture`. `sources[i]` lists the source views of view `i`
/// (indices into the capture's images, best first: the view selection's) for the multi-view
/// terms; `out` receives the outputs; `progress(fraction, message)` is called every
/// `log_every` iterations; `checkpoint(files)` after each checkpoint written (paths relative
/// to `out`). With a `refiner` and `loss.patchmatch > 0`, the PatchMatch rounds of mutual
/// supervision run after the iterations `TrainOptions::refine_round_after` names, each
/// followed by a checkpoint.
#[allow(clippy::too_many_arguments)]
pub fn train(
    gpu: &Gpu,
    capture: &Capture,
    opts: &TrainOptions,
    sources: &[Vec<usize>],
    start: Start,
    out: &Path,
    mut refiner: Option<&mut dyn DepthRefiner>,
    progress: &mut dyn FnMut(f64, String),
    checkpoint: &mut dyn FnMut(Vec<String>),
) -> Result<TrainOutput, TrainError> {
    let t0 = Instant::now();
    std::fs::create_dir_all(out).map_err(io(out))?;
    let mut run = Run::start(gpu, capture, opts, sources, start, t0)?;
    let loop_start = Instant::now();
    let first_iteration = run.iteration;
    // Seconds per iteration over the iterations this call ran (none: a resume at the end).
    let rate = |it: u32| {
        (it > first_iteration)
            .then(|| loop_start.elapsed().as_secs_f64() / (it - first_iteration) as f64)
    };
    while run.iteration < opts.iterations {
        let it = run.iteration + 1;
        let weights = run.step(it)?;
        run.iteration = it;
        // The round renders the model as trained so far, before this iteration's
        // densification or opacity reset: the schedules make them coincide (paper: rounds
        // at 3k, 6k, 9k, 12k, resets every 3k), and a reset model is all but transparent,
        // which left a round almost nothing to seed.
        let round = match refiner.as_mut() {
            Some(r) if opts.refine_round_after(it) => {
                run.patchmatch_round(it, &mut **r, progress)?;
                true
            }
            _ => false,
        };
        // The held-out curve scores the model as trained too: the fast schedule evaluates
        // every 300 iterations, where its opacity resets fall.
        if opts.eval_every > 0 && it % opts.eval_every == 0 {
            run.evaluate(it)?;
        }
        run.densify_or_reset(it)?;
        if it % opts.log_every == 0 || it == opts.iterations {
            run.log(it, &weights, progress)?;
        }
        let checkpoint_now =
            opts.checkpoint_every > 0 && it % opts.checkpoint_every == 0 && it < opts.iterations;
        if checkpoint_now || round {
            if let Some(rate) = rate(it) {
                run.metrics.seconds_per_iteration = rate;
            }
            run.checkpoint(it, out, checkpoint)?;
        }
    }
    // A resume with no iteration left keeps the figure its checkpoint carries.
    if let Some(rate) = rate(run.iteration) {
        run.metrics.seconds_per_iteration = rate;
    }
    run.finish(out)
}

/// One run between its iterations: the kernels, the views, the device state and what the
/// metrics have gathered so far.
pub(super) struct Run<'a> {
    pub(super) gpu: &'a Gpu,
    pub(super) opts: &'a TrainOptions,
    pub(super) sources: &'a [Vec<usize>],
    pub(super) rasterizer: Rasterizer,
    pub(super) losses: LossKernels,
    pub(super) stats_kernel: StatsKernel,
    pub(super) views: Vec<TrainView>,
    /// Held-out views (every `test_every`-th).
    pub(super) test: Vec<bool>,
    pub(super) train_ids: Vec<usize>,
    pub(super) extent: f32,
    pub(super) full_stride: usize,
    pub(super) state: DeviceState,
    pub(super) scratch: LossScratch,
    pub(super) pixels: usize,
    pub(super) grad_image: GpuBuffer<f32>,
    pub(super) accumulation: Accumulation,
    /// The background colour, trained by its own Adam (3 floats).
    pub(super) background: GpuBuffer<f32>,
    pub(super) background_adam: GpuAdam,
    /// The loop's renders read no intersection count back; the PatchMatch rounds' and
    /// held-out renders are exact.
    pub(super) capacities: ViewCapacities,
    /// L_pm's target per view, from the last PatchMatch round.
    pub(super) targets: Vec<Option<Target>>,
    pub(super) rng: Rng,
    /// The views still to visit in this pass (shuffled).
    pub(super) order: Vec<usize>,
    pub(super) reset_done: bool,
    pub(super) iteration: u32,
    pub(super) metrics: TrainMetrics,
    /// Phase times of the timed iterations (one per `log_every`).
    pub(super) timed: Vec<PhaseSeconds>,
    pub(super) densify_seconds: f64,
    /// The wall seconds of the runs this one resumes (0 for a fresh run), and when this
    /// call began: `metrics.seconds` is their sum at every checkpoint and at the end.
    pub(super) seconds_before: f64,
    pub(super) started: Instant,
}

impl<'a> Run<'a> {
    /// Uploads the views and the starting state (fresh or resumed) and scores the held-out
    /// views of a fresh run.
    fn start(
        gpu: &'a Gpu,
        capture: &Capture,
        opts: &'a TrainOptions,
        sources: &'a [Vec<usize>],
        start: Start,
        started: Instant,
    ) -> Result<Self, TrainError> {
        let rasterizer = Rasterizer::new(gpu)?;
        let losses = LossKernels::new(gpu)?;
        let stats_kernel = StatsKernel::new(gpu)?;
        let views = upload_views(gpu, capture, opts.max_size)?;
        let names: Vec<&str> = views.iter().map(|v| v.name.as_str()).collect();
        let test = held_out(&names, opts.test_every);
        let train_ids: Vec<usize> = (0..views.len()).filter(|&i| !test[i]).collect();
        if train_ids.is_empty() {
            return Err(TrainError::NoViews(format!(
                "{} images, every {}th held out",
                views.len(),
                opts.test_every
            )));
        }
        let geometries: Vec<ViewGeometry> = views.iter().map(|v| v.geometry).collect();
        let extent = scene_extent(&geometries);
        let full_stride = stride(opts.sh_degree);

        let mut targets: Vec<Option<Target>> = (0..views.len()).map(|_| None).collect();
        let resumed = match start {
            Start::Init(cloud) => {
                let (g, init) = initial_gaussians(opts.init, cloud, capture, opts)?;
                let g = with_degree(&g, opts.sh_degree);
                let metrics = TrainMetrics {
                    adapter: gpu.adapter.name.clone(),
                    iterations: opts.iterations,
                    resumed_from: None,
                    init: Some(init.into()),
                    train_views: train_ids.len(),
                    held_out_views: views.len() - train_ids.len(),
                    width: views[train_ids[0]].geometry.width,
                    height: views[train_ids[0]].geometry.height,
                    splats: g.len(),
                    curve: Vec::new(),
                    densify: Vec::new(),
                    held_out: Vec::new(),
                    held_out_psnr_initial: 0.0,
                    held_out_curve: Vec::new(),
                    held_out_psnr: 0.0,
                    held_out_ssim: 0.0,
                    seconds: 0.0,
                    seconds_per_iteration: 0.0,
                    phase_seconds: PhaseSeconds::default(),
                    kernel_seconds: Vec::new(),
                    densify_seconds: 0.0,
                    peak_device_bytes: 0,
                    intersection_overflows: 0,
                    background: [0.0; 3],
                    refinement: Vec::new(),
                    options: opts.clone(),
                };
                let n = g.data.len();
                Resumed {
                    host: HostState {
                        stride: full_stride,
                        params: g.data,
                        m: vec![0.0; n],
                        v: vec![0.0; n],
                    },
                    stats: None,
                    iteration: 0,
                    rng: Rng::new(opts.seed),
                    order: Vec::new(),
                    reset_done: false,
                    metrics,
                    adam_step: 0,
                    background: None,
                }
            }
            Start::Resume(dir) => {
                let (header, host, stats) = read_checkpoint(dir, full_stride)?;
                for name in &header.targets {
                    let Some(i) = views.iter().position(|v| &v.name == name) else {
                        continue;
                    };
                    let depth = read_target(dir, &views[i])?;
                    targets[i] = Some(Target::upload(gpu, depth)?);
                }
                let mut metrics = header.metrics;
                metrics.resumed_from = Some(header.iteration);
                metrics.iterations = opts.iterations;
                metrics.options = opts.clone();
                Resumed {
                    host,
                    stats,
                    iteration: header.iteration,
                    rng: Rng::new(header.rng),
                    // Only training views: a checkpoint from before the held-out split sorted
                    // by name may list a view that is held out now.
                    order: header
                        .order
                        .into_iter()
                        .filter(|&i| i < views.len() && !test[i])
                        .collect(),
                    reset_done: header.reset_done,
                    metrics,
                    adam_step: header.adam_step,
                    background: header.background,
                }
            }
        };
        let state = DeviceState::upload(
            gpu,
            &resumed.host,
            opts.sh_degree,
            resumed.adam_step,
            resumed.stats.as_deref(),
        )?;
        let pixels = views.iter().map(|v| v.geometry.pixels()).max().unwrap_or(0);
        // The background starts from the mean colour of the training images' borders, or
        // where the checkpoint left it.
        let background = resumed
            .background
            .unwrap_or_else(|| border_colour(&views, &train_ids));
        let background = gpu.upload("train background", &background)?;
        let background_adam = GpuAdam::new(gpu, 3, 3, opts.lr.epsilon)?;
        background_adam.set_learning_rates(gpu, &[opts.lr.background; 3]);
        let mut run = Run {
            gpu,
            opts,
            sources,
            scratch: LossScratch::new(gpu, pixels)?,
            pixels,
            grad_image: gpu.storage::<f32>("train grad image", pixels * OUT_STRIDE)?,
            accumulation: rasterizer.best_accumulation(),
            capacities: ViewCapacities::new(gpu, views.len())?,
            rasterizer,
            losses,
            stats_kernel,
            test,
            train_ids,
            extent,
            full_stride,
            state,
            background,
            background_adam,
            targets,
            rng: resumed.rng,
            order: resumed.order,
            reset_done: resumed.reset_done,
            iteration: resumed.iteration,
            densify_seconds: resumed.metrics.densify_seconds,
            seconds_before: resumed.metrics.seconds,
            started,
            metrics: resumed.metrics,
            timed: Vec::new(),
            views,
        };
        if run.iteration == 0 {
            let border = border_colour(&run.views, &run.train_ids);
            let scored = run.score_held_out(border, None)?;
            run.metrics.held_out_psnr_initial = mean_psnr(&scored);
        }
        Ok(run)
    }

    /// The held-out views scored against the current Gaussians (and rendered into
    /// `renders`).
    fn score_held_out(
        &self,
        background: [f32; 3],
        renders: Option<&Path>,
    ) -> Result<Vec<HeldOut>, TrainError> {
        score_held_out(
            self.gpu,
            &self.rasterizer,
            &self.state.gaussians,
            &self.views,
            &self.test,
            self.opts,
            background,
            renders,
        )
    }

    fn read_background(&self) -> Result<[f32; 3], TrainError> {
        let bg = self.gpu.read_back(&self.background)?;
        Ok([bg[0], bg[1], bg[2]])
    }

    /// After iteration `it`: densification (clone, split, prune) and the opacity reset when
    /// their schedules say so. Sync point: the state goes to the host and back.
    fn densify_or_reset(&mut self, it: u32) -> Result<(), TrainError> {
        let opts = self.opts;
        let densify_now = it >= opts.densify.from
            && it <= opts.densify.until
            && it.is_multiple_of(opts.densify.every);
        // A reset needs iterations to recover from: none in the last third of a reset period
        // (a run shortened with `iterations` would otherwise end on one).
        let reset_now = opts.densify.opacity_reset_every > 0
            && it.is_multiple_of(opts.densify.opacity_reset_every)
            && it < opts.densify.until
            && opts.iterations - it >= opts.densify.opacity_reset_every / 3;
        if !(densify_now || reset_now) {
            return Ok(());
        }
        let t = Instant::now();
        self.capacities.sync(self.gpu)?;
        let before = self.state.gaussians.len as usize;
        let (mut h, stats) = self.state.download(self.gpu, self.full_stride)?;
        if densify_now {
            let (next, counts) = densify(
                &h,
                &stats,
                &opts.densify,
                self.extent,
                opts.max_splats,
                self.reset_done,
                &mut self.rng,
            );
            self.metrics.densify.push(DensifyRecord::new(it, counts));
            h = next;
        }
        if reset_now {
            reset_opacity(&mut h, opts.densify.reset_opacity);
            self.reset_done = true;
        }
        let step = self.state.adam.step;
        // A densification starts the statistics afresh; an opacity reset alone keeps them.
        let kept = (!densify_now).then_some(stats.as_slice());
        self.state = DeviceState::upload(self.gpu, &h, opts.sh_degree, step, kept)?;
        self.capacities.rescale(before, h.len());
        self.densify_seconds += t.elapsed().as_secs_f64();
        Ok(())
    }

    /// Sync point every `log_every`: the loss scalars (and the intersection counts the
    /// renders needed) become a curve point and a progress line.
    fn log(
        &mut self,
        it: u32,
        weights: &TermWeights,
        progress: &mut dyn FnMut(f64, String),
    ) -> Result<(), TrainError> {
        let opts = self.opts;
        let v = self.scratch.read_scalars(self.gpu)?;
        let short = self.capacities.sync(self.gpu)?;
        if short > 0 {
            debug!(
                iteration = it,
                views = short,
                "renders ran short of intersection slots; capacities grown"
            );
        }
        let point = curve_point(it, self.state.gaussians.len as usize, &v, weights, opts);
        progress(
            it as f64 / opts.iterations as f64,
            format!(
                "iter {it}/{} loss {:.4} psnr {:.2} splats {}",
                opts.iterations, point.total, point.train_psnr, point.splats
            ),
        );
        self.metrics.curve.push(point);
        Ok(())
    }

    /// The held-out PSNR curve's next point.
    fn evaluate(&mut self, it: u32) -> Result<(), TrainError> {
        let background = self.read_background()?;
        let scored = self.score_held_out(background, None)?;
        self.metrics.held_out_curve.push((it, mean_psnr(&scored)));
        Ok(())
    }

    /// Mutual supervision's PatchMatch round after iteration `it`: every training view's
    /// rendered depth + normal goes to `refiner`, whose kept pixels become L_pm's targets.
    fn patchmatch_round(
        &mut self,
        it: u32,
        refiner: &mut dyn DepthRefiner,
        progress: &mut dyn FnMut(f64, String),
    ) -> Result<(), TrainError> {
        let opts = self.opts;
        let gpu = self.gpu;
        let t = Instant::now();
        progress(
            it as f64 / opts.iterations as f64,
            format!("iter {it}/{}: PatchMatch round", opts.iterations),
        );
        let render = RenderOptions {
            sh_degree: opts.sh_degree_at(it),
            ..Default::default()
        };
        let refine_error = |source| TrainError::Refine {
            iteration: it,
            source,
        };
        // The renders seed the refiner where they lie: no read-back.
        let mut seeded = 0;
        for (i, v) in self.views.iter().enumerate() {
            if self.test[i] {
                continue;
            }
            let frame =
                self.rasterizer
                    .forward(gpu, &self.state.gaussians, &v.geometry, &render)?;
            refiner.seed(i, &frame.image).map_err(refine_error)?;
            seeded += 1;
        }
        let next = refiner.refine().map_err(refine_error)?;
        let (mut changed, mut compared) = (0.0f64, 0usize);
        let mut kept = 0;
        for (i, depth) in next.targets.into_iter().enumerate() {
            let Some(depth) = depth.filter(|_| !self.test[i]) else {
                continue;
            };
            if let Some(old) = &self.targets[i] {
                for (&a, &b) in old.depth.iter().zip(&depth) {
                    if a > 0.0 && b > 0.0 {
                        changed += ((b - a) / a).abs() as f64;
                        compared += 1;
                    }
                }
            }
            let target = Target::upload(gpu, depth)?;
            kept += target.valid;
            self.targets[i] = Some(target);
        }
        let record = RefineRound {
            iteration: it,
            seconds: t.elapsed().as_secs_f64(),
            views: seeded,
            pixels_seeded: next.pixels_seeded,
            pixels_kept: kept,
            target_change: self
                .metrics
                .refinement
                .last()
                .map(|_| changed / compared.max(1) as f64),
        };
        info!(
            iteration = it,
            kept = record.pixels_kept,
            seeded = record.pixels_seeded,
            seconds = record.seconds,
            "PatchMatch round"
        );
        self.metrics.refinement.push(record);
        Ok(())
    }

    /// Writes `out/checkpoint/` after iteration `it` and hands its files to `checkpoint`.
    fn checkpoint(
        &mut self,
        it: u32,
        out: &Path,
        checkpoint: &mut dyn FnMut(Vec<String>),
    ) -> Result<(), TrainError> {
        let (h, stats) = self.state.download(self.gpu, self.full_stride)?;
        self.metrics.splats = h.len();
        self.metrics.densify_seconds = self.densify_seconds;
        self.metrics.seconds = self.seconds_before + self.started.elapsed().as_secs_f64();
        let background = self.read_background()?;
        let header = CheckpointHeader {
            iteration: it,
            stride: self.full_stride,
            splats: h.len(),
            sh_degree: self.opts.sh_degree,
            adam_step: self.state.adam.step,
            rng: self.rng.state(),
            order: self.order.clone(),
            reset_done: self.reset_done,
            metrics: self.metrics.clone(),
            targets: self
                .views
                .iter()
                .zip(&self.targets)
                .filter(|(_, t)| t.is_some())
                .map(|(v, _)| v.name.clone())
                .collect(),
            background: Some(background),
        };
        let files = write_checkpoint(out, &header, &h, &stats, &self.views, &self.targets)?;
        checkpoint(files);
        Ok(())
    }

    /// The outputs: `splats.ply`, the held-out renders and scores, `metrics.json`.
    fn finish(mut self, out: &Path) -> Result<TrainOutput, TrainError> {
        let (host, _) = self.state.download(self.gpu, self.full_stride)?;
        let gaussians = Gaussians {
            sh_degree: self.opts.sh_degree,
            data: host.params,
        };
        gaussians
            .write_ply(&out.join("splats.ply"))
            .map_err(io(&out.join("splats.ply")))?;

        let renders = out.join("renders");
        std::fs::create_dir_all(&renders).map_err(io(&renders))?;
        let background = self.read_background()?;
        let held_out = self.score_held_out(background, Some(&renders))?;
        let m = &mut self.metrics;
        m.background = background;
        m.held_out = held_out;
        let k = m.held_out.len().max(1) as f64;
        m.held_out_psnr = mean_psnr(&m.held_out);
        m.held_out_ssim = m.held_out.iter().map(|h| h.ssim).sum::<f64>() / k;
        m.splats = gaussians.len();
        m.seconds = self.seconds_before + self.started.elapsed().as_secs_f64();
        if !self.timed.is_empty() {
            let n = self.timed.len() as f64;
            let mean = |f: fn(&PhaseSeconds) -> f64| self.timed.iter().map(f).sum::<f64>() / n;
            m.phase_seconds = PhaseSeconds {
                render: mean(|p| p.render),
                losses: mean(|p| p.losses),
                backward: mean(|p| p.backward),
                optimizer: mean(|p| p.optimizer),
            };
            let (kernels, _) = self.gpu.take_kernel_times();
            m.kernel_seconds = kernels
                .into_iter()
                .map(|k| KernelSeconds {
                    kernel: k.kernel.into(),
                    passes: k.passes as f64 / n,
                    seconds: k.seconds / n,
                })
                .collect();
        }
        m.densify_seconds = self.densify_seconds;
        m.intersection_overflows += self.capacities.overflows;
        let path = out.join("metrics.json");
        std::fs::write(&path, serde_json::to_string_pretty(&m).expect("json"))
            .map_err(io(&path))?;
        info!(
            splats = gaussians.len(),
            psnr = m.held_out_psnr,
            seconds = m.seconds,
            "training done"
        );
        Ok(TrainOutput {
            gaussians,
            metrics: self.metrics,
        })
    }
}

/// Where [`Run::start`] picks up: a fresh state or a checkpoint's.
struct Resumed {
    host: HostState,
    stats: Option<Vec<f32>>,
    iteration: u32,
    rng: Rng,
    order: Vec<usize>,
    reset_done: bool,
    metrics: TrainMetrics,
    adam_step: u32,
    background: Option<[f32; 3]>,
}

fn curve_point(
    iteration: u32,
    splats: usize,
    v: &LossValues,
    w: &TermWeights,
    opts: &TrainOptions,
) -> CurvePoint {
    let rgb = (1.0 - w.dssim as f64) * v.l1 + w.dssim as f64 * v.dssim;
    let mv = if iteration >= opts.loss.multiview_from {
        opts.loss.multiview_geometric as f64 * v.multiview_geometric
            + opts.loss.multiview_photometric as f64 * v.multiview_photometric
    } else {
        0.0
    };
    CurvePoint {
        iteration,
        splats,
        l1: v.l1,
        dssim: v.dssim,
        depth: v.depth,
        depth_normal: v.depth_normal,
        flatten: v.flatten,
        multiview_geometric: v.multiview_geometric,
        multiview_photometric: v.multiview_photometric,
        total: rgb
            + w.depth as f64 * v.depth
            + w.depth_normal as f64 * v.depth_normal
            + w.flatten as f64 * v.flatten
            + mv,
        train_psnr: v.psnr(),
    }
}

/// `g` laid out at SH degree `degree` (extra bands zero, missing ones dropped).
fn with_degree(g: &Gaussians, degree: u32) -> Gaussians {
    if g.sh_degree == degree {
        return g.clone();
    }
    let mut out = Gaussians::new(degree);
    let (from, to) = (g.stride(), out.stride());
    out.data = vec![0.0; g.len() * to];
    for i in 0..g.len() {
        let n = from.min(to);
        out.data[i * to..i * to + n].copy_from_slice(&g.data[i * from..i * from + n]);
    }
    out
}
