//! One training iteration (ARCHITECTURE.md, "Planar Gaussians"): render a training view
//! (bounded, no read-back), record the loss kernels into the upstream gradient, run the
//! rasterizer's backward into the pooled buffers with the flattening term and the
//! densification statistics, and step the Adam kernels. Nothing is read back; a timed
//! iteration (one in `log_every`) waits for each phase to split the time.

use std::time::Instant;

use super::adam::{LearningRates, lr_table};
use super::losses::{LossTargets, MultiviewTerms, Sampling, SourceView, TermWeights};
use super::render::RenderOptions;
use super::train::{PhaseSeconds, Run, TrainError};

/// L_gc's error cap in pixels: a larger disagreement is an occlusion, not a depth to fix.
const MULTIVIEW_ERROR_CAP_PX: f32 = 4.0;

impl Run<'_> {
    /// Iteration `it`; returns the loss weights it used (for the curve).
    pub(super) fn step(&mut self, it: u32) -> Result<TermWeights, TrainError> {
        let gpu = self.gpu;
        let opts = self.opts;
        if self.order.is_empty() {
            self.order = self.train_ids.clone();
            shuffle(&mut self.order, &mut self.rng);
        }
        let view = &self.views[self.order.pop().expect("refilled")];
        let timing = it.is_multiple_of(opts.log_every);
        let wait = || {
            let _ = gpu.device.poll(wgpu::PollType::wait_indefinitely());
        };
        if timing {
            // Only the timed iterations count in the kernel profile (when one is on).
            gpu.discard_kernel_passes();
        }
        let lr = lr_table(
            self.full_stride,
            LearningRates {
                mean: opts.position_lr(it) * self.extent,
                rotation: opts.lr.rotation,
                log_scale: opts.lr.scale,
                opacity: opts.lr.opacity,
                sh: opts.lr.sh_dc,
            },
        );
        self.state.adam.set_learning_rates(gpu, &lr);
        self.state.adam.eps = opts.lr.epsilon;

        let t = Instant::now();
        let render = RenderOptions {
            sh_degree: opts.sh_degree_at(it),
            ..Default::default()
        };
        let frame = self.capacities.forward(
            &self.rasterizer,
            gpu,
            &self.state.gaussians,
            view.index,
            &view.geometry,
            &render,
        )?;
        if timing {
            wait();
        }
        let t_render = t.elapsed().as_secs_f64();

        let t = Instant::now();
        let target = self.targets[view.index].as_ref().filter(|t| t.valid > 0);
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
            let candidates: Vec<usize> = self
                .sources
                .get(view.index)
                .map(|s| s.iter().copied().filter(|&j| !self.test[j]).collect())
                .unwrap_or_default();
            if candidates.is_empty() {
                None
            } else {
                let j = candidates[(self.rng.next_u64() % candidates.len() as u64) as usize];
                let f = self.capacities.forward(
                    &self.rasterizer,
                    gpu,
                    &self.state.gaussians,
                    j,
                    &self.views[j].geometry,
                    &render,
                )?;
                Some((j, f))
            }
        } else {
            None
        };
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&self.grad_image.buffer, 0, None);
        self.losses.record_image_terms(
            gpu,
            &mut enc,
            &view.geometry,
            &frame.image,
            &self.grad_image,
            &LossTargets {
                rgb: &view.rgb,
                background: &self.background,
                edge_weights: &view.edge_weights,
                depth: target.map(|t| (&t.buffer, t.valid)),
            },
            &weights,
            &mut self.scratch,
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
            self.losses.record_multiview(
                gpu,
                &mut enc,
                &view.geometry,
                &frame.image,
                &view.rgb,
                &SourceView {
                    geometry: &self.views[*j].geometry,
                    image: &src.image,
                    rgb: &self.views[*j].rgb,
                },
                &self.grad_image,
                &terms,
                &self.scratch,
            )?;
        }
        gpu.queue.submit([enc.finish()]);
        if timing {
            wait();
        }
        let t_losses = t.elapsed().as_secs_f64();

        let t = Instant::now();
        let state = &self.state;
        self.rasterizer.backward_into(
            gpu,
            &state.gaussians,
            &frame,
            &self.grad_image,
            self.accumulation,
            &state.backward,
        )?;
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        self.losses.record_flatten(
            gpu,
            &mut enc,
            &view.geometry,
            &state.gaussians.buffer,
            (state.gaussians.len, self.full_stride as u32),
            &frame.tile_counts,
            &state.backward.grads,
            weights.flatten,
            &self.scratch,
        )?;
        if it <= opts.densify.until {
            self.stats_kernel.record(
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
        let floats = self.state.gaussians.len as usize * self.full_stride;
        let state = &mut self.state;
        state.adam.record_step(
            gpu,
            &mut enc,
            &state.gaussians.buffer,
            &state.backward.grads,
            floats,
        )?;
        self.background_adam.record_step(
            gpu,
            &mut enc,
            &self.background,
            &self.scratch.background_grad,
            3,
        )?;
        gpu.queue.submit([enc.finish()]);
        if timing {
            wait();
            self.timed.push(PhaseSeconds {
                render: t_render,
                losses: t_losses,
                backward: t_backward,
                optimizer: t.elapsed().as_secs_f64(),
            });
            gpu.collect_kernel_times()?;
        }
        let frame_bytes = frame.bytes(self.state.gaussians.len as usize);
        self.metrics.peak_device_bytes = self
            .metrics
            .peak_device_bytes
            .max(self.state.bytes() + frame_bytes + scratch_bytes(self.pixels));
        Ok(weights)
    }
}

/// Bytes of the loss scratch buffers for `pixels` pixels.
fn scratch_bytes(pixels: usize) -> u64 {
    (pixels * (15 + 9 + 9 + 6 + super::render::OUT_STRIDE) * 4) as u64
}

/// Fisher–Yates with the run's generator.
fn shuffle(v: &mut [usize], rng: &mut comvs_core::random::Rng) {
    for i in (1..v.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        v.swap(i, j);
    }
}
