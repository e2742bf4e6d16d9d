//! The planar Gaussian trainer (ARCHITECTURE.md, "Planar Gaussians"), GPU-resident:
//!
//! - the training images are uploaded once, as RGBA8 words (4 bytes a pixel, not f32), with
//!   each view's L_dn edge weights; every `test_every`-th image is held out (LLFF);
//! - each iteration renders one training view (shuffled order), records the loss kernels into
//!   the upstream gradient, runs the rasterizer's backward into pooled buffers, adds the
//!   flattening term and the densification statistics, and steps the Adam kernel;
//! - sync points, all documented: the loss scalars every `log_every` iterations, read with
//!   the intersection counts the loop's renders needed (4 bytes a view: the renders are
//!   bounded by per-view capacities, [`ViewCapacities`], and read no count back; a view's
//!   first render is exact, one 4-byte read-back); a timed iteration (one in `log_every`)
//!   waits for its phases one by one to split the time; the whole state at each
//!   densification step, opacity reset and checkpoint; the PatchMatch rounds' renders; the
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

use super::adam::{LearningRates, lr_table};
pub use super::checkpoint::has_checkpoint;
use super::checkpoint::{CheckpointHeader, Target, read_checkpoint, read_target, write_checkpoint};
use super::densify::{HostState, StatsKernel, densify, reset_opacity};
use super::device_state::DeviceState;
use super::gaussians::{Gaussians, stride};
use super::held_out::{mean_psnr, score_held_out};
use super::init::{InitError, initial_gaussians};
use super::losses::{
    LossKernels, LossScratch, LossTargets, LossValues, MultiviewTerms, Sampling, SourceView,
    TermWeights,
};
pub use super::mutual::{DepthRefiner, RenderedGeometry};
use super::optimizer::GpuAdam;
use super::render::{OUT_STRIDE, Rasterizer, RenderOptions, ViewCapacities};
pub use super::train_metrics::{
    CurvePoint, DensifyRecord, HeldOut, InitStatsRecord, PhaseSeconds, RefineRound, TrainMetrics,
};
use super::train_views::border_colour;
pub use super::train_views::{TrainView, held_out, scene_extent, upload_views};
use crate::gpu::{Gpu, GpuError};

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
    let rasterizer = Rasterizer::new(gpu)?;
    let losses = LossKernels::new(gpu)?;
    let stats_kernel = StatsKernel::new(gpu)?;
    let views = upload_views(gpu, capture, opts.max_size)?;
    let test = held_out(views.len(), opts.test_every);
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

    // The starting state: fresh or resumed.
    // L_pm's target per view: the device buffer, its valid pixels, and the host copy (for the
    // change between rounds and the checkpoint).
    let mut targets: Vec<Option<Target>> = (0..views.len()).map(|_| None).collect();
    let (host, stats, mut iteration, mut rng, mut order, mut reset_done, mut metrics, adam_step) =
        match start {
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
                    densify_seconds: 0.0,
                    peak_device_bytes: 0,
                    intersection_overflows: 0,
                    background: [0.0; 3],
                    refinement: Vec::new(),
                    options: opts.clone(),
                };
                let n = g.data.len();
                (
                    HostState {
                        stride: full_stride,
                        params: g.data,
                        m: vec![0.0; n],
                        v: vec![0.0; n],
                    },
                    None,
                    0,
                    Rng::new(opts.seed),
                    Vec::new(),
                    false,
                    metrics,
                    0,
                )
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
                (
                    host,
                    stats,
                    header.iteration,
                    Rng::new(header.rng),
                    header.order,
                    header.reset_done,
                    metrics,
                    header.adam_step,
                )
            }
        };
    let mut state = DeviceState::upload(gpu, &host, opts.sh_degree, adam_step, stats.as_deref())?;
    drop(stats);
    let pixels = views.iter().map(|v| v.geometry.pixels()).max().unwrap_or(0);
    let mut scratch = LossScratch::new(gpu, pixels)?;
    let grad_image = gpu.storage::<f32>("train grad image", pixels * OUT_STRIDE)?;
    let accumulation = rasterizer.best_accumulation();
    // The loop's renders read no intersection count back (ViewCapacities); the PatchMatch
    // rounds' and held-out renders are exact.
    let mut capacities = ViewCapacities::new(gpu, views.len())?;
    // The background colour, trained by its own Adam (3 floats), starting from the mean
    // colour of the training images' borders.
    let background = gpu.upload("train background", &border_colour(&views, &train_ids))?;
    let mut background_adam = GpuAdam::new(gpu, 3, 3, opts.lr.epsilon)?;
    background_adam.set_learning_rates(gpu, &[opts.lr.background; 3]);
    let mut timed: Vec<PhaseSeconds> = Vec::new();
    let mut densify_seconds = metrics.densify_seconds;
    if iteration == 0 {
        let scored = score_held_out(
            gpu,
            &rasterizer,
            &state.gaussians,
            &views,
            &test,
            opts,
            border_colour(&views, &train_ids),
            None,
        )?;
        metrics.held_out_psnr_initial = mean_psnr(&scored);
    }
    let loop_start = Instant::now();
    let first_iteration = iteration;
    let wait = || {
        let _ = gpu.device.poll(wgpu::PollType::wait_indefinitely());
    };

    while iteration < opts.iterations {
        let it = iteration + 1;
        if order.is_empty() {
            order = train_ids.clone();
            shuffle(&mut order, &mut rng);
        }
        let view = &views[order.pop().expect("refilled")];
        let timing = it % opts.log_every == 0;
        let lr = lr_table(
            full_stride,
            LearningRates {
                mean: opts.position_lr(it) * extent,
                rotation: opts.lr.rotation,
                log_scale: opts.lr.scale,
                opacity: opts.lr.opacity,
                sh: opts.lr.sh_dc,
            },
        );
        state.adam.set_learning_rates(gpu, &lr);
        state.adam.eps = opts.lr.epsilon;

        let t = Instant::now();
        let render = RenderOptions {
            sh_degree: opts.sh_degree_at(it),
            ..Default::default()
        };
        let frame = capacities.forward(
            &rasterizer,
            gpu,
            &state.gaussians,
            view.index,
            &view.geometry,
            &render,
        )?;
        if timing {
            wait();
        }
        let t_render = t.elapsed().as_secs_f64();

        let t = Instant::now();
        let target = targets[view.index].as_ref().filter(|t| t.valid > 0);
        let weights = TermWeights {
            dssim: opts.loss.dssim,
            rgb: 1.0,
            depth: if target.is_some() {
                opts.loss.patchmatch
            } else {
                0.0
            },
            depth_normal: if it >= opts.loss.depth_normal_from {
                opts.loss.depth_normal
            } else {
                0.0
            },
            flatten: opts.loss.flatten,
        };
        // The multi-view terms: one of the view's (training) source views, rendered too.
        let multiview = it >= opts.loss.multiview_from
            && (opts.loss.multiview_geometric > 0.0 || opts.loss.multiview_photometric > 0.0);
        let source = if multiview {
            let candidates: Vec<usize> = sources
                .get(view.index)
                .map(|s| s.iter().copied().filter(|&j| !test[j]).collect())
                .unwrap_or_default();
            if candidates.is_empty() {
                None
            } else {
                let j = candidates[(rng.next_u64() % candidates.len() as u64) as usize];
                let f = capacities.forward(
                    &rasterizer,
                    gpu,
                    &state.gaussians,
                    j,
                    &views[j].geometry,
                    &render,
                )?;
                Some((j, f))
            }
        } else {
            None
        };
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&grad_image.buffer, 0, None);
        losses.record_image_terms(
            gpu,
            &mut enc,
            &view.geometry,
            &frame.image,
            &grad_image,
            &LossTargets {
                rgb: &view.rgb,
                background: &background,
                edge_weights: &view.edge_weights,
                depth: target.map(|t| (&t.buffer, t.valid)),
            },
            &weights,
            &mut scratch,
        )?;
        if let Some((j, src)) = &source {
            let terms = MultiviewTerms {
                geometric: opts.loss.multiview_geometric,
                photometric: opts.loss.multiview_photometric,
                radius: opts.ncc_patch / 2,
                max_error: opts.multiview_max_error_px,
                cap: MULTIVIEW_ERROR_CAP_PX,
                sampling: Sampling::new(view.geometry.pixels(), opts.multiview_pixels, it),
            };
            losses.record_multiview(
                gpu,
                &mut enc,
                &view.geometry,
                &frame.image,
                &view.rgb,
                &SourceView {
                    geometry: &views[*j].geometry,
                    image: &src.image,
                    rgb: &views[*j].rgb,
                },
                &grad_image,
                &terms,
                &scratch,
            )?;
        }
        gpu.queue.submit([enc.finish()]);
        if timing {
            wait();
        }
        let t_losses = t.elapsed().as_secs_f64();

        let t = Instant::now();
        rasterizer.backward_into(
            gpu,
            &state.gaussians,
            &frame,
            &grad_image,
            accumulation,
            &state.backward,
        )?;
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        losses.record_flatten(
            gpu,
            &mut enc,
            &view.geometry,
            &state.gaussians.buffer,
            (state.gaussians.len, full_stride as u32),
            &frame.tile_counts,
            &state.backward.grads,
            weights.flatten,
            &scratch,
        )?;
        if it <= opts.densify.until {
            stats_kernel.record(
                gpu,
                &mut enc,
                state.gaussians.len,
                (view.geometry.width, view.geometry.height),
                &state.backward.grad_projected,
                &frame.tile_counts,
                &state.stats,
            )?;
        }
        gpu.queue.submit([enc.finish()]);
        if timing {
            wait();
        }
        let t_backward = t.elapsed().as_secs_f64();

        let t = Instant::now();
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        let floats = state.gaussians.len as usize * full_stride;
        state.adam.record_step(
            gpu,
            &mut enc,
            &state.gaussians.buffer,
            &state.backward.grads,
            floats,
        )?;
        background_adam.record_step(gpu, &mut enc, &background, &scratch.background_grad, 3)?;
        gpu.queue.submit([enc.finish()]);
        if timing {
            wait();
            timed.push(PhaseSeconds {
                render: t_render,
                losses: t_losses,
                backward: t_backward,
                optimizer: t.elapsed().as_secs_f64(),
            });
        }
        let frame_bytes = frame.bytes(state.gaussians.len as usize);
        metrics.peak_device_bytes = metrics
            .peak_device_bytes
            .max(state.bytes() + frame_bytes + scratch_bytes(pixels));
        drop(frame);
        iteration = it;

        let densify_now =
            it >= opts.densify.from && it <= opts.densify.until && it % opts.densify.every == 0;
        // A reset needs iterations to recover from: none in the last third of a reset period
        // (a run shortened with `iterations` would otherwise end on one).
        let reset_now = opts.densify.opacity_reset_every > 0
            && it % opts.densify.opacity_reset_every == 0
            && it < opts.densify.until
            && opts.iterations - it >= opts.densify.opacity_reset_every / 3;
        if densify_now || reset_now {
            let t = Instant::now();
            capacities.sync(gpu)?;
            let before = state.gaussians.len as usize;
            let (mut h, stats) = state.download(gpu, full_stride)?;
            if densify_now {
                let (next, counts) = densify(
                    &h,
                    &stats,
                    &opts.densify,
                    extent,
                    opts.max_splats,
                    reset_done,
                    &mut rng,
                );
                metrics.densify.push(DensifyRecord::new(it, counts));
                h = next;
            }
            if reset_now {
                reset_opacity(&mut h, opts.densify.reset_opacity);
                reset_done = true;
            }
            let step = state.adam.step;
            // A densification starts the statistics afresh; an opacity reset alone keeps them.
            let kept = (!densify_now).then_some(stats.as_slice());
            state = DeviceState::upload(gpu, &h, opts.sh_degree, step, kept)?;
            capacities.rescale(before, h.len());
            densify_seconds += t.elapsed().as_secs_f64();
        }

        if it % opts.log_every == 0 || it == opts.iterations {
            let v = scratch.read_scalars(gpu)?;
            let short = capacities.sync(gpu)?;
            if short > 0 {
                debug!(
                    iteration = it,
                    views = short,
                    "renders ran short of intersection slots; capacities grown"
                );
            }
            let point = curve_point(it, state.gaussians.len as usize, &v, &weights, opts, it);
            progress(
                it as f64 / opts.iterations as f64,
                format!(
                    "iter {it}/{} loss {:.4} psnr {:.2} splats {}",
                    opts.iterations, point.total, point.train_psnr, point.splats
                ),
            );
            metrics.curve.push(point);
        }

        if opts.eval_every > 0 && it % opts.eval_every == 0 {
            let bg = gpu.read_back(&background)?;
            let scored = score_held_out(
                gpu,
                &rasterizer,
                &state.gaussians,
                &views,
                &test,
                opts,
                [bg[0], bg[1], bg[2]],
                None,
            )?;
            metrics.held_out_curve.push((it, mean_psnr(&scored)));
        }

        let round = refiner.is_some() && opts.refine_round_after(it);
        if round {
            let t = Instant::now();
            progress(
                it as f64 / opts.iterations as f64,
                format!("iter {it}/{}: PatchMatch round", opts.iterations),
            );
            let render = RenderOptions {
                sh_degree: opts.sh_degree_at(it),
                ..Default::default()
            };
            let mut renders = Vec::with_capacity(views.len());
            for (i, v) in views.iter().enumerate() {
                if test[i] {
                    renders.push(None);
                    continue;
                }
                let frame = rasterizer.forward(gpu, &state.gaussians, &v.geometry, &render)?;
                renders.push(Some(RenderedGeometry::from_frame(
                    &gpu.read_back(&frame.image)?,
                )));
            }
            let pixels_seeded = renders
                .iter()
                .flatten()
                .map(|r| r.alpha.iter().filter(|&&a| a >= 0.5).count())
                .sum();
            let refiner = refiner.as_mut().expect("checked");
            let next = refiner
                .refine(&renders)
                .map_err(|source| TrainError::Refine {
                    iteration: it,
                    source,
                })?;
            let (mut changed, mut compared) = (0.0f64, 0usize);
            let mut kept = 0;
            for (i, depth) in next.into_iter().enumerate() {
                let Some(depth) = depth.filter(|_| !test[i]) else {
                    continue;
                };
                if let Some(old) = &targets[i] {
                    for (&a, &b) in old.depth.iter().zip(&depth) {
                        if a > 0.0 && b > 0.0 {
                            changed += ((b - a) / a).abs() as f64;
                            compared += 1;
                        }
                    }
                }
                let t = Target::upload(gpu, depth)?;
                kept += t.valid;
                targets[i] = Some(t);
            }
            let record = RefineRound {
                iteration: it,
                seconds: t.elapsed().as_secs_f64(),
                views: renders.iter().flatten().count(),
                pixels_seeded,
                pixels_kept: kept,
                target_change: metrics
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
            metrics.refinement.push(record);
        }

        let checkpoint_now =
            opts.checkpoint_every > 0 && it % opts.checkpoint_every == 0 && it < opts.iterations;
        if checkpoint_now || round {
            let (h, stats) = state.download(gpu, full_stride)?;
            metrics.splats = h.len();
            metrics.densify_seconds = densify_seconds;
            let header = CheckpointHeader {
                iteration: it,
                stride: full_stride,
                splats: h.len(),
                sh_degree: opts.sh_degree,
                adam_step: state.adam.step,
                rng: rng.state(),
                order: order.clone(),
                reset_done,
                metrics: metrics.clone(),
                targets: views
                    .iter()
                    .zip(&targets)
                    .filter(|(_, t)| t.is_some())
                    .map(|(v, _)| v.name.clone())
                    .collect(),
            };
            let files = write_checkpoint(out, &header, &h, &stats, &views, &targets)?;
            checkpoint(files);
        }
    }
    drop(host);
    let (host, _) = state.download(gpu, full_stride)?;
    let gaussians = Gaussians {
        sh_degree: opts.sh_degree,
        data: host.params,
    };
    gaussians
        .write_ply(&out.join("splats.ply"))
        .map_err(io(&out.join("splats.ply")))?;

    // Held-out views: scored and rendered to renders/.
    let renders = out.join("renders");
    std::fs::create_dir_all(&renders).map_err(io(&renders))?;
    let bg = gpu.read_back(&background)?;
    metrics.background = [bg[0], bg[1], bg[2]];
    metrics.held_out = score_held_out(
        gpu,
        &rasterizer,
        &state.gaussians,
        &views,
        &test,
        opts,
        metrics.background,
        Some(&renders),
    )?;
    let k = metrics.held_out.len().max(1) as f64;
    metrics.held_out_psnr = mean_psnr(&metrics.held_out);
    metrics.held_out_ssim = metrics.held_out.iter().map(|h| h.ssim).sum::<f64>() / k;
    metrics.splats = gaussians.len();
    metrics.seconds += t0.elapsed().as_secs_f64();
    let done = (iteration - first_iteration).max(1) as f64;
    metrics.seconds_per_iteration = loop_start.elapsed().as_secs_f64() / done;
    if !timed.is_empty() {
        let n = timed.len() as f64;
        metrics.phase_seconds = PhaseSeconds {
            render: timed.iter().map(|p| p.render).sum::<f64>() / n,
            losses: timed.iter().map(|p| p.losses).sum::<f64>() / n,
            backward: timed.iter().map(|p| p.backward).sum::<f64>() / n,
            optimizer: timed.iter().map(|p| p.optimizer).sum::<f64>() / n,
        };
    }
    metrics.densify_seconds = densify_seconds;
    metrics.intersection_overflows += capacities.overflows;
    let path = out.join("metrics.json");
    std::fs::write(&path, serde_json::to_string_pretty(&metrics).expect("json"))
        .map_err(io(&path))?;
    info!(
        splats = gaussians.len(),
        psnr = metrics.held_out_psnr,
        seconds = metrics.seconds,
        "training done"
    );
    Ok(TrainOutput { gaussians, metrics })
}

fn scratch_bytes(pixels: usize) -> u64 {
    (pixels * (15 + 9 + 9 + 6 + OUT_STRIDE) * 4) as u64
}

/// L_gc's error cap in pixels: a larger disagreement is an occlusion, not a depth to fix.
const MULTIVIEW_ERROR_CAP_PX: f32 = 4.0;

fn curve_point(
    iteration: u32,
    splats: usize,
    v: &LossValues,
    w: &TermWeights,
    opts: &TrainOptions,
    it: u32,
) -> CurvePoint {
    let rgb = (1.0 - w.dssim as f64) * v.l1 + w.dssim as f64 * v.dssim;
    let mv = if it >= opts.loss.multiview_from {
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

/// Fisher–Yates with the run's generator.
fn shuffle(v: &mut [usize], rng: &mut Rng) {
    for i in (1..v.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        v.swap(i, j);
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
