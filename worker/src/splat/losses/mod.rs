//! The training losses (ARCHITECTURE.md, "Planar Gaussians") as GPU kernels. Image-space
//! terms read a render (the frame's `OUT_STRIDE` floats per pixel) and add dL/d(render
//! outputs) into the upstream-gradient image the rasterizer's backward consumes; the
//! flattening term adds to the parameter gradients after the backward. Every term also adds
//! its unweighted value to a slot of a small scalar buffer, read back only every few
//! iterations ([`LossScratch::read_scalars`], a documented sync point). CPU twins in f64:
//! [`reference`].
//!
//! - L_rgb = (1 − λ)·L1 + λ·(1 − SSIM) of the render composited over the trained background
//!   colour: `loss_ssim_moments.wgsl`, `loss_ssim.wgsl`, `loss_rgb_rows.wgsl`,
//!   `loss_rgb_grad.wgsl` (the 11×11 window as two 11-tap passes each way; the last pass also
//!   sums the background's gradient);
//! - L_pm (PatchMatch depth target): `loss_depth.wgsl`;
//! - L_dn (edge-aware depth–normal): `loss_depth_normal.wgsl` + `loss_depth_normal_grad.wgsl`;
//! - L_s (flattening): `loss_flatten_count.wgsl` + `loss_flatten.wgsl`;
//! - L_gc and L_pc (multi-view, against one source view's render and image):
//!   `loss_multiview_geometric.wgsl` + `loss_multiview_photometric.wgsl`.

pub mod reference;

use bytemuck::{Pod, Zeroable};
use comvs_core::scene::ViewGeometry;

use crate::gpu::{Gpu, GpuBuffer, GpuError, Kernel};
use crate::splat::window::record_windows;

/// Mirrors WGSL `LossParams` (shaders/common/loss.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct LossParams {
    pub width: u32,
    pub height: u32,
    pub n_gaussians: u32,
    pub record_stride: u32,
    pub dssim: f32,
    pub w_rgb: f32,
    pub w_depth: f32,
    pub w_depth_normal: f32,
    pub w_flatten: f32,
    pub inv_depth_count: f32,
    pub _pad0: f32,
    pub _pad1: f32,
    pub k: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<LossParams>() == 64);

/// The slots of the scalar buffers, in order (WGSL `SLOT_*`). The image terms sum into one
/// buffer over the iterations between two reads; the flattening term uses a second one,
/// cleared at every call, where `visible` counts the Gaussians it averages over (its second
/// pass divides by it) and `flatten` sums their smallest scale.
pub const SCALARS: [&str; 9] = [
    "l1",
    "ssim",
    "depth",
    "depth_normal",
    "flatten",
    "visible",
    "mse",
    "multiview_geometric",
    "multiview_photometric",
];
const SLOT_FLATTEN: usize = 4;
const SLOT_VISIBLE: usize = 5;

/// The weight of each term in one iteration (0 leaves the term out).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TermWeights {
    /// λ of the SSIM part of L_rgb.
    pub dssim: f32,
    pub rgb: f32,
    pub depth: f32,
    pub depth_normal: f32,
    pub flatten: f32,
}

/// The loss values of an interval, unweighted means (read back every few iterations).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct LossValues {
    pub l1: f64,
    /// 1 − SSIM.
    pub dssim: f64,
    pub depth: f64,
    pub depth_normal: f64,
    /// Mean smallest scale of the visible Gaussians.
    pub flatten: f64,
    /// Mean squared colour error of the rendered training views (unclamped renders).
    pub mse: f64,
    pub multiview_geometric: f64,
    pub multiview_photometric: f64,
}

impl LossValues {
    /// PSNR in dB of the training views from `mse`.
    pub fn psnr(&self) -> f64 {
        10.0 * (1.0 / self.mse.max(1e-20)).log10()
    }
}

/// One view's targets on the device.
pub struct LossTargets<'a> {
    /// RGBA8 words, one per pixel.
    pub rgb: &'a GpuBuffer<u32>,
    /// The background colour the render is composited over (3 floats, trained).
    pub background: &'a GpuBuffer<f32>,
    /// L_dn's edge-aware weight per pixel ([`reference::edge_weights`]).
    pub edge_weights: &'a GpuBuffer<f32>,
    /// L_pm's target depth (0 = none) and its number of valid pixels.
    pub depth: Option<(&'a GpuBuffer<f32>, usize)>,
}

/// Scratch buffers for renders of up to `pixels` pixels, reused every iteration.
pub struct LossScratch {
    rows: GpuBuffer<f32>,
    coeff: GpuBuffer<f32>,
    coeff_rows: GpuBuffer<f32>,
    /// dL/d(background), summed over the last call's image (cleared by every call).
    pub background_grad: GpuBuffer<f32>,
    stencil: GpuBuffer<f32>,
    pub scalars: GpuBuffer<u32>,
    flatten: GpuBuffer<u32>,
    no_depth: GpuBuffer<f32>,
    /// The forward–backward error per reference pixel (−1 where not evaluated), from the
    /// geometric term for the photometric term's mask.
    mv_error: GpuBuffer<f32>,
    /// Calls whose values the scalars hold (the means divide by it).
    pub accumulated: u32,
}

impl LossScratch {
    pub fn new(gpu: &Gpu, pixels: usize) -> Result<Self, GpuError> {
        Ok(Self {
            rows: gpu.storage("loss ssim rows", pixels * 15)?,
            coeff: gpu.storage("loss ssim coefficients", pixels * 9)?,
            coeff_rows: gpu.storage("loss ssim coefficient rows", pixels * 9)?,
            background_grad: gpu.storage("loss background grad", 4)?,
            stencil: gpu.storage("loss depth-normal stencil", pixels * 6)?,
            scalars: gpu.storage("loss scalars", SCALARS.len())?,
            flatten: gpu.storage("loss flatten scalars", SCALARS.len())?,
            no_depth: gpu.storage("loss no depth target", 1)?,
            mv_error: gpu.storage("loss multiview error", pixels)?,
            accumulated: 0,
        })
    }

    /// Reads the scalars back and clears them (a full stall: call it every few iterations):
    /// the image terms as means over the iterations since the last read, the flattening term
    /// as of its last call.
    pub fn read_scalars(&mut self, gpu: &Gpu) -> Result<LossValues, GpuError> {
        let as_f64 = |bits: Vec<u32>| -> Vec<f64> {
            bits.iter().map(|&b| f32::from_bits(b) as f64).collect()
        };
        let v = as_f64(gpu.read_back(&self.scalars)?);
        let f = as_f64(gpu.read_back(&self.flatten)?);
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&self.scalars.buffer, 0, None);
        gpu.queue.submit([enc.finish()]);
        let n = self.accumulated.max(1) as f64;
        self.accumulated = 0;
        Ok(LossValues {
            l1: v[0] / n,
            dssim: v[1] / n,
            depth: v[2] / n,
            depth_normal: v[3] / n,
            mse: v[6] / n,
            multiview_geometric: v[7] / n,
            multiview_photometric: v[8] / n,
            flatten: if f[SLOT_VISIBLE] > 0.0 {
                f[SLOT_FLATTEN] / f[SLOT_VISIBLE]
            } else {
                0.0
            },
        })
    }
}

/// Mirrors WGSL `MultiviewParams` (shaders/common/multiview.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct MultiviewParams {
    pub width: u32,
    pub height: u32,
    pub src_width: u32,
    pub src_height: u32,
    pub k_ref: [f32; 4],
    pub k_src: [f32; 4],
    pub rt: [[f32; 4]; 3],
    pub radius: u32,
    pub sample_stride: u32,
    pub sample_offset: u32,
    pub _pad0: u32,
    pub cap: f32,
    pub max_error: f32,
    pub w_geometric: f32,
    pub w_photometric: f32,
    pub inv_samples: f32,
    pub _pad1: f32,
    pub _pad2: f32,
    pub _pad3: f32,
}
const _: () = assert!(std::mem::size_of::<MultiviewParams>() == 144);

/// Which reference pixels the multi-view terms evaluate: p with (p + offset) % stride == 0,
/// so at most `max` of `pixels` (PGSR samples 102,400) with a new offset every iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sampling {
    pub stride: u32,
    pub offset: u32,
}

impl Sampling {
    pub fn new(pixels: usize, max: u32, iteration: u32) -> Self {
        let stride = (pixels as u64).div_ceil(max.max(1) as u64).max(1) as u32;
        Self {
            stride,
            offset: iteration.wrapping_mul(2_654_435_761) % stride,
        }
    }

    pub fn contains(&self, p: usize) -> bool {
        (p as u64 + self.offset as u64).is_multiple_of(self.stride as u64)
    }

    /// How many of `pixels` are sampled.
    pub fn count(&self, pixels: usize) -> usize {
        (0..pixels).filter(|&p| self.contains(p)).count()
    }
}

/// The multi-view terms' settings for one iteration.
#[derive(Debug, Clone, Copy)]
pub struct MultiviewTerms {
    pub geometric: f32,
    pub photometric: f32,
    /// Patch radius: 3 for PGSR's 7×7.
    pub radius: u32,
    /// L_pc keeps pixels whose forward–backward error is at most this (px).
    pub max_error: f32,
    /// L_gc's error cap (px).
    pub cap: f32,
    pub sampling: Sampling,
}

/// The source view of a multi-view term: its geometry, its render, its image.
pub struct SourceView<'a> {
    pub geometry: &'a ViewGeometry,
    pub image: &'a GpuBuffer<f32>,
    pub rgb: &'a GpuBuffer<u32>,
}

pub struct LossKernels {
    ssim_moments: Kernel,
    ssim: Kernel,
    rgb_rows: Kernel,
    rgb_grad: Kernel,
    depth: Kernel,
    depth_normal: Kernel,
    depth_normal_grad: Kernel,
    flatten_count: Kernel,
    flatten: Kernel,
    multiview_geometric: Kernel,
    multiview_photometric: Kernel,
}

impl LossKernels {
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        Ok(Self {
            ssim_moments: Kernel::new(gpu, "loss_ssim_moments.wgsl")?,
            ssim: Kernel::new(gpu, "loss_ssim.wgsl")?,
            rgb_rows: Kernel::new(gpu, "loss_rgb_rows.wgsl")?,
            rgb_grad: Kernel::new(gpu, "loss_rgb_grad.wgsl")?,
            depth: Kernel::new(gpu, "loss_depth.wgsl")?,
            depth_normal: Kernel::new(gpu, "loss_depth_normal.wgsl")?,
            depth_normal_grad: Kernel::new(gpu, "loss_depth_normal_grad.wgsl")?,
            flatten_count: Kernel::new(gpu, "loss_flatten_count.wgsl")?,
            flatten: Kernel::new(gpu, "loss_flatten.wgsl")?,
            multiview_geometric: Kernel::new(gpu, "loss_multiview_geometric.wgsl")?,
            multiview_photometric: Kernel::new(gpu, "loss_multiview_photometric.wgsl")?,
        })
    }

    fn params(
        camera: &ViewGeometry,
        weights: &TermWeights,
        depth_count: usize,
        gaussians: (u32, u32),
    ) -> LossParams {
        let k = &camera.intrinsics;
        LossParams {
            width: camera.width,
            height: camera.height,
            n_gaussians: gaussians.0,
            record_stride: gaussians.1,
            dssim: weights.dssim,
            w_rgb: weights.rgb,
            w_depth: weights.depth,
            w_depth_normal: weights.depth_normal,
            w_flatten: weights.flatten,
            inv_depth_count: 1.0 / depth_count.max(1) as f32,
            k: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
            ..Zeroable::zeroed()
        }
    }

    /// Records the image-space terms of one render `image` (`OUT_STRIDE` floats per pixel of
    /// `camera`), adding their gradients into `grad_image` (same layout, cleared by the
    /// caller). L_rgb always runs (its values are the PSNR's basis); the others when weighted.
    #[allow(clippy::too_many_arguments)]
    pub fn record_image_terms(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        camera: &ViewGeometry,
        image: &GpuBuffer<f32>,
        grad_image: &GpuBuffer<f32>,
        targets: &LossTargets,
        weights: &TermWeights,
        scratch: &mut LossScratch,
    ) -> Result<(), GpuError> {
        let pixels = camera.pixels();
        if scratch.rows.len < pixels * 15 {
            return Err(GpuError::TooLarge {
                what: "loss scratch".into(),
                message: format!("sized for fewer than the render's {pixels} pixels"),
            });
        }
        let depth_count = targets.depth.map_or(0, |(_, n)| n);
        let uniform = gpu.uniform(
            "loss params",
            &Self::params(camera, weights, depth_count, (0, 0)),
        );
        let size = (camera.width, camera.height);
        let u = uniform.as_entire_binding();
        let s = scratch.scalars.binding();
        encoder.clear_buffer(&scratch.background_grad.buffer, 0, None);
        // The four L_rgb passes share one binding list; each binds what it uses.
        let rgb_bindings = [
            u.clone(),
            s.clone(),
            image.binding(),
            targets.rgb.binding(),
            targets.background.binding(),
            scratch.rows.binding(),
            scratch.coeff.binding(),
            scratch.coeff_rows.binding(),
            grad_image.binding(),
            scratch.background_grad.binding(),
        ];
        for k in [
            &self.ssim_moments,
            &self.ssim,
            &self.rgb_rows,
            &self.rgb_grad,
        ] {
            k.record_image(gpu, encoder, size, &rgb_bindings)?;
        }
        if weights.depth > 0.0 || targets.depth.is_some() {
            let target = targets.depth.map_or(&scratch.no_depth, |(t, _)| t);
            if target.len >= pixels {
                self.depth.record_image(
                    gpu,
                    encoder,
                    size,
                    &[
                        u.clone(),
                        s.clone(),
                        image.binding(),
                        target.binding(),
                        grad_image.binding(),
                    ],
                )?;
            }
        }
        if weights.depth_normal > 0.0 && camera.width > 2 && camera.height > 2 {
            self.depth_normal.record_image(
                gpu,
                encoder,
                size,
                &[
                    u.clone(),
                    s.clone(),
                    image.binding(),
                    targets.edge_weights.binding(),
                    scratch.stencil.binding(),
                    grad_image.binding(),
                ],
            )?;
            self.depth_normal_grad.record_image(
                gpu,
                encoder,
                size,
                &[u, s, scratch.stencil.binding(), grad_image.binding()],
            )?;
        }
        scratch.accumulated += 1;
        Ok(())
    }

    /// Records L_s over the first `n` Gaussians of `records` (`stride` floats each), adding
    /// its gradient into `grads` (run it after the rasterizer's backward wrote them).
    /// `tile_counts` (the frame's) says which are visible.
    #[allow(clippy::too_many_arguments)]
    pub fn record_flatten(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        camera: &ViewGeometry,
        records: &GpuBuffer<f32>,
        (n, stride): (u32, u32),
        tile_counts: &GpuBuffer<u32>,
        grads: &GpuBuffer<f32>,
        weight: f32,
        scratch: &LossScratch,
    ) -> Result<(), GpuError> {
        let weights = TermWeights {
            flatten: weight,
            ..Default::default()
        };
        let uniform = gpu.uniform(
            "loss params",
            &Self::params(camera, &weights, 0, (n, stride)),
        );
        let u = uniform.as_entire_binding();
        encoder.clear_buffer(&scratch.flatten.buffer, 0, None);
        let s = scratch.flatten.binding();
        let stride = stride as usize;
        let windows = record_windows(gpu, n, stride);
        let uniforms: Vec<wgpu::Buffer> = windows.iter().map(|w| w.uniform(gpu)).collect();
        for (w, wu) in windows.iter().zip(&uniforms) {
            self.flatten_count.record_linear(
                gpu,
                encoder,
                w.count,
                &[
                    u.clone(),
                    s.clone(),
                    w.bind(records, stride),
                    tile_counts.binding(),
                    wu.as_entire_binding(),
                ],
            )?;
        }
        // The second pass divides by the count of every window's first pass.
        if weight > 0.0 {
            for (w, wu) in windows.iter().zip(&uniforms) {
                self.flatten.record_linear(
                    gpu,
                    encoder,
                    w.count,
                    &[
                        u.clone(),
                        s.clone(),
                        w.bind(records, stride),
                        tile_counts.binding(),
                        w.bind(grads, stride),
                        wu.as_entire_binding(),
                    ],
                )?;
            }
        }
        Ok(())
    }

    /// Records L_gc and then L_pc of the reference render `image` (of `camera`, with its
    /// target `rgb`) against `source`, adding their gradients into `grad_image`.
    #[allow(clippy::too_many_arguments)]
    pub fn record_multiview(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        camera: &ViewGeometry,
        image: &GpuBuffer<f32>,
        rgb: &GpuBuffer<u32>,
        source: &SourceView,
        grad_image: &GpuBuffer<f32>,
        terms: &MultiviewTerms,
        scratch: &LossScratch,
    ) -> Result<(), GpuError> {
        let pixels = camera.pixels();
        if scratch.mv_error.len < pixels {
            return Err(GpuError::TooLarge {
                what: "loss scratch".into(),
                message: format!("sized for fewer than the render's {pixels} pixels"),
            });
        }
        let pair = reference::Pair::new(camera, source.geometry);
        let k4 = |k: &comvs_core::scene::Intrinsics| {
            [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32]
        };
        let samples = terms.sampling.count(pixels);
        let params = MultiviewParams {
            width: camera.width,
            height: camera.height,
            src_width: source.geometry.width,
            src_height: source.geometry.height,
            k_ref: k4(&camera.intrinsics),
            k_src: k4(&source.geometry.intrinsics),
            rt: std::array::from_fn(|i| {
                [
                    pair.r[i][0] as f32,
                    pair.r[i][1] as f32,
                    pair.r[i][2] as f32,
                    pair.t[i] as f32,
                ]
            }),
            radius: terms.radius,
            sample_stride: terms.sampling.stride,
            sample_offset: terms.sampling.offset,
            cap: terms.cap,
            max_error: terms.max_error,
            w_geometric: terms.geometric,
            w_photometric: terms.photometric,
            inv_samples: 1.0 / samples.max(1) as f32,
            ..Zeroable::zeroed()
        };
        let uniform = gpu.uniform("multiview params", &params);
        let size = (camera.width, camera.height);
        self.multiview_geometric.record_image(
            gpu,
            encoder,
            size,
            &[
                uniform.as_entire_binding(),
                scratch.scalars.binding(),
                image.binding(),
                source.image.binding(),
                scratch.mv_error.binding(),
                grad_image.binding(),
            ],
        )?;
        self.multiview_photometric.record_image(
            gpu,
            encoder,
            size,
            &[
                uniform.as_entire_binding(),
                scratch.scalars.binding(),
                image.binding(),
                rgb.binding(),
                source.rgb.binding(),
                scratch.mv_error.binding(),
                grad_image.binding(),
            ],
        )
    }
}
