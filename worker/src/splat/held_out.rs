//! The held-out views (every `test_every`-th image): scored (PSNR, SSIM) during and after
//! training, and rendered to `renders/` at the end.

use std::path::Path;

use comvs_core::data::view_file_stem;
use comvs_core::formats::pfm::write_pfm;
use comvs_core::options::TrainOptions;

use super::gaussians::GpuGaussians;
use super::losses::reference::{psnr, ssim};
use super::render::{OUT_STRIDE, Rasterizer, RenderOptions, channel};
use super::train::{HeldOut, TrainError, TrainView, io};
use crate::gpu::Gpu;

/// Renders and scores every held-out view (`test`), writing `renders/` when given a folder.
#[allow(clippy::too_many_arguments)]
pub(super) fn score_held_out(
    gpu: &Gpu,
    rasterizer: &Rasterizer,
    gaussians: &GpuGaussians,
    views: &[TrainView],
    test: &[bool],
    opts: &TrainOptions,
    background: [f32; 3],
    write: Option<&Path>,
) -> Result<Vec<HeldOut>, TrainError> {
    let render = RenderOptions {
        sh_degree: opts.sh_degree,
        ..Default::default()
    };
    let mut out = Vec::new();
    for (i, v) in views.iter().enumerate() {
        if !test[i] {
            continue;
        }
        let frame = rasterizer.forward(gpu, gaussians, &v.geometry, &render)?;
        // Read-back of a held-out render: at the start and the end of a run only.
        let image = gpu.read_back(&frame.image)?;
        out.push(render_held_out(write, v, &image, background)?);
    }
    Ok(out)
}

pub(super) fn mean_psnr(scored: &[HeldOut]) -> f64 {
    scored.iter().map(|h| h.psnr).sum::<f64>() / scored.len().max(1) as f64
}

/// Scores a held-out render against the image and, given a folder, writes its
/// `NAME.png`, `NAME.depth.pfm` and `NAME.normal.pfm` there.
pub(super) fn render_held_out(
    dir: Option<&Path>,
    v: &TrainView,
    image: &[f32],
    background: [f32; 3],
) -> Result<HeldOut, TrainError> {
    let (w, h) = (v.geometry.width, v.geometry.height);
    let px = (w * h) as usize;
    let stem = view_file_stem(&v.name);
    let rgb: Vec<f64> = (0..px)
        .flat_map(|p| (0..3).map(move |c| (p, c)))
        .map(|(p, c)| {
            let o = p * OUT_STRIDE;
            let composited =
                image[o + channel::RGB + c] + (1.0 - image[o + channel::ALPHA]) * background[c];
            (composited as f64).clamp(0.0, 1.0)
        })
        .collect();
    let scored = HeldOut {
        name: v.name.clone(),
        psnr: psnr(&rgb, &v.target),
        ssim: ssim(&rgb, &v.target, w as usize, h as usize),
    };
    let Some(dir) = dir else {
        return Ok(scored);
    };
    let bytes: Vec<u8> = rgb.iter().map(|&c| (c * 255.0).round() as u8).collect();
    let png = dir.join(format!("{stem}.png"));
    image::save_buffer(&png, &bytes, w, h, image::ColorType::Rgb8)
        .map_err(|e| io(&png)(std::io::Error::other(e)))?;
    let depth: Vec<f32> = (0..px)
        .map(|p| {
            let d = image[p * OUT_STRIDE + channel::DEPTH];
            if d.is_finite() && d > 0.0 { d } else { 0.0 }
        })
        .collect();
    let path = dir.join(format!("{stem}.depth.pfm"));
    write_pfm(&path, w, h, 1, &depth).map_err(io(&path))?;
    let normal: Vec<f32> = (0..px)
        .flat_map(|p| (0..3).map(move |c| image[p * OUT_STRIDE + channel::NORMAL + c]))
        .collect();
    let path = dir.join(format!("{stem}.normal.pfm"));
    write_pfm(&path, w, h, 3, &normal).map_err(io(&path))?;
    Ok(scored)
}
