//! Fitting random Gaussians to one image with Adam: the rasterizer's end-to-end check
//! (`comvs fit-image`).
//!
//! Each iteration: upload the parameters, render (one intersection-count read-back), read the
//! image back, form dL/dC of the MSE on the CPU, upload it, run the backward pass, read the
//! gradients back, step Adam on the CPU. That is three stalls per iteration — fine for a
//! check, not the trainer's design.

use std::path::Path;
use std::time::Instant;

use comvs_core::geometry::{IDENTITY, Pose};
use comvs_core::scene::Intrinsics;

use super::adam::{Adam, LearningRates};
use super::gaussians::Gaussians;
use comvs_core::random::Rng;
use comvs_core::scene::ViewGeometry;

use super::render::{OUT_STRIDE, Rasterizer, RenderOptions, channel};
use crate::gpu::{Gpu, GpuError};

#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    pub iterations: u32,
    pub splats: usize,
    pub sh_degree: u32,
    pub seed: u64,
    pub rates: LearningRates,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            iterations: 300,
            splats: 5000,
            sh_degree: 0,
            seed: 1,
            rates: LearningRates {
                mean: 2e-3,
                rotation: 1e-2,
                log_scale: 1e-2,
                opacity: 5e-2,
                sh: 1e-2,
            },
        }
    }
}

impl FitOptions {
    pub fn validate(&self) -> Result<(), String> {
        if self.splats == 0 {
            return Err("splats must be > 0".into());
        }
        if self.sh_degree > 3 {
            return Err(format!("SH degree is at most 3, got {}", self.sh_degree));
        }
        Ok(())
    }
}

pub struct FitResult {
    pub gaussians: Gaussians,
    /// Final render, RGB in [0, 1] (clamped), row-major.
    pub rgb: Vec<f32>,
    pub psnr: f64,
    /// PSNR after each iteration's forward pass.
    pub psnr_curve: Vec<f64>,
    pub seconds: f64,
    pub camera: ViewGeometry,
}

/// The camera the fit renders through: identity pose, focal = width, principal point at the
/// image centre (any pinhole works for a 2-D fit).
pub fn fit_camera(width: u32, height: u32) -> ViewGeometry {
    ViewGeometry {
        width,
        height,
        intrinsics: Intrinsics {
            fx: width as f64,
            fy: width as f64,
            cx: width as f64 / 2.0,
            cy: height as f64 / 2.0,
        },
        pose: Pose {
            rotation: IDENTITY,
            translation: [0.0; 3],
        },
    }
}

pub fn psnr(a: &[f32], b: &[f32]) -> f64 {
    let mse = a
        .iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - *y as f64).powi(2))
        .sum::<f64>()
        / a.len().max(1) as f64;
    10.0 * (1.0 / mse.max(1e-20)).log10()
}

/// Random planar Gaussians spread over the view at depth ≈ 3, coloured from the target.
pub fn random_gaussians(target: &[f32], camera: &ViewGeometry, options: &FitOptions) -> Gaussians {
    let mut rng = Rng::new(options.seed);
    let k = camera.intrinsics;
    let (w, h) = (camera.width as f64, camera.height as f64);
    let footprint = (w * h / options.splats as f64).sqrt();
    let mut g = Gaussians::new(options.sh_degree);
    for _ in 0..options.splats {
        let (u, v) = (rng.f64() * w, rng.f64() * h);
        let z = 3.0 + 0.2 * (rng.f64() - 0.5);
        let px = ((v as usize).min(camera.height as usize - 1) * camera.width as usize
            + (u as usize).min(camera.width as usize - 1))
            * 3;
        let s = (footprint * z / k.fx).ln() as f32;
        let q: [f32; 4] = std::array::from_fn(|_| (rng.f64() - 0.5) as f32);
        g.push(
            [
                ((u - k.cx) / k.fx * z) as f32,
                ((v - k.cy) / k.fy * z) as f32,
                z as f32,
            ],
            q,
            [s, s, s - 2.0],
            0.0,
            [target[px], target[px + 1], target[px + 2]],
        );
    }
    g
}

/// Fits `options.splats` Gaussians to `target` (RGB in [0, 1], `width × height`).
pub fn fit_image(
    gpu: &Gpu,
    rasterizer: &Rasterizer,
    target: &[f32],
    (width, height): (u32, u32),
    options: &FitOptions,
) -> Result<FitResult, GpuError> {
    let camera = fit_camera(width, height);
    let mut gaussians = random_gaussians(target, &camera, options);
    let render = RenderOptions {
        planar: false,
        ..Default::default()
    };
    let mut adam = Adam::new(gaussians.stride(), gaussians.len(), options.rates);
    let pixels = camera.pixels();
    let mut grad_image = vec![0.0f32; pixels * OUT_STRIDE];
    let gpu_gaussians = gaussians.upload(gpu)?;
    let grad_buffer = gpu.upload("fit grad image", &grad_image)?;
    let accumulation = rasterizer.best_accumulation();
    let mut curve = Vec::new();
    let start = Instant::now();
    let mut rgb = vec![0.0f32; pixels * 3];
    for it in 0..=options.iterations {
        gpu.queue.write_buffer(
            &gpu_gaussians.buffer.buffer,
            0,
            bytemuck::cast_slice(&gaussians.data),
        );
        let frame = rasterizer.forward(gpu, &gpu_gaussians, &camera, &render)?;
        let image = gpu.read_back(&frame.image)?;
        for p in 0..pixels {
            for c in 0..3 {
                rgb[3 * p + c] = image[p * OUT_STRIDE + channel::RGB + c].clamp(0.0, 1.0);
            }
        }
        curve.push(psnr(&rgb, target));
        if it == options.iterations {
            break;
        }
        // MSE over all channels: dL/dC = 2 (C − target) / (3 P).
        let scale = 2.0 / (3 * pixels) as f32;
        for p in 0..pixels {
            for c in 0..3 {
                grad_image[p * OUT_STRIDE + c] =
                    scale * (image[p * OUT_STRIDE + c] - target[3 * p + c]);
            }
        }
        gpu.queue
            .write_buffer(&grad_buffer.buffer, 0, bytemuck::cast_slice(&grad_image));
        let grads = rasterizer.backward(gpu, &gpu_gaussians, &frame, &grad_buffer, accumulation)?;
        let grads = gpu.read_back(&grads)?;
        adam.step(&mut gaussians.data, &grads);
    }
    Ok(FitResult {
        gaussians,
        psnr: *curve.last().unwrap_or(&0.0),
        psnr_curve: curve,
        rgb,
        seconds: start.elapsed().as_secs_f64(),
        camera,
    })
}

/// Loads an 8-bit image as RGB in [0, 1], shrunk (box filter, as views are) so its longer
/// side is at most `max_size` when given.
pub fn load_image(path: &Path, max_size: Option<u32>) -> Result<(Vec<f32>, u32, u32), String> {
    let img = image::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let rgb = img.to_rgb8();
    let size = comvs_core::scene::fit_size(img.width(), img.height(), max_size.unwrap_or(0));
    let rgb = if size == rgb.dimensions() {
        rgb
    } else {
        comvs_core::scene::resample::shrink(&rgb, size)
    };
    let (w, h) = rgb.dimensions();
    Ok((
        rgb.as_raw().iter().map(|&v| v as f32 / 255.0).collect(),
        w,
        h,
    ))
}

/// Writes `render.png`, `splats.ply` (3DGS layout) and `metrics.json` into `dir`.
pub fn write_outputs(dir: &Path, result: &FitResult, options: &FitOptions) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let bytes: Vec<u8> = result
        .rgb
        .iter()
        .map(|v| (v * 255.0).round() as u8)
        .collect();
    let (w, h) = (result.camera.width, result.camera.height);
    image::save_buffer(dir.join("render.png"), &bytes, w, h, image::ColorType::Rgb8)
        .map_err(|e| format!("render.png: {e}"))?;
    result
        .gaussians
        .write_ply(&dir.join("splats.ply"))
        .map_err(|e| format!("splats.ply: {e}"))?;
    let metrics = serde_json::json!({
        "width": w,
        "height": h,
        "splats": result.gaussians.len(),
        "sh_degree": options.sh_degree,
        "iterations": options.iterations,
        "seed": options.seed,
        "psnr": result.psnr,
        "psnr_initial": result.psnr_curve.first(),
        "seconds": result.seconds,
        "psnr_curve": result.psnr_curve,
    });
    std::fs::write(
        dir.join("metrics.json"),
        serde_json::to_string_pretty(&metrics).unwrap(),
    )
    .map_err(|e| format!("metrics.json: {e}"))
}
