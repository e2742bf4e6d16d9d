//! A splat state larger than the device's storage-binding limit (1 M Gaussians with SH degree
//! 3 against lavapipe's 128 MiB) renders, back-propagates, steps Adam and trains window by
//! window (`splat::window`). The limit is lowered on a device of this test's own (wgpu enforces
//! it there), so a few
//! thousand Gaussians span several windows, and every result is compared with the same work
//! on the shared device, where one window holds them all.

mod plane_capture;
mod splat_scene;

use comvs_core::options::TrainOptions;
use comvs_core::testing::Rng;
use comvs_worker::gpu::{Gpu, GpuError};
use comvs_worker::splat::losses::{LossKernels, LossScratch};
use comvs_worker::splat::optimizer::GpuAdam;
use comvs_worker::splat::render::OUT_STRIDE;
use comvs_worker::splat::train::{Start, train};
use comvs_worker::splat::window::records_per_window;
use comvs_worker::splat::{Gaussians, Rasterizer, RenderOptions};
use splat_scene::{camera, scene};

/// The binding limit of the windowed device: above every per-pixel and per-Gaussian buffer of
/// these tests, below their parameter records.
const LIMIT: u64 = 256 << 10;

/// A device that itself binds at most `LIMIT` bytes: wgpu's validation refuses any larger
/// binding, so a kernel that bound the records whole would fail here.
fn windowed_gpu() -> Gpu {
    let gpu = Gpu::with_binding_limit(LIMIT).unwrap();
    assert_eq!(gpu.limits.max_storage_buffer_binding_size, LIMIT);
    gpu
}

fn max_abs(v: &[f32]) -> f32 {
    v.iter().fold(0.0f32, |m, x| m.max(x.abs()))
}

/// Forward, backward, the flattening term and an Adam step of one state, on `gpu`.
fn one_step(gpu: &Gpu, g: &Gaussians) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let r = Rasterizer::new(gpu).unwrap();
    let cam = camera();
    let gg = g.upload(gpu).unwrap();
    let opt = RenderOptions {
        background: [0.2, 0.5, 0.8],
        ..Default::default()
    };
    let frame = r.forward(gpu, &gg, &cam, &opt).unwrap();
    let image = gpu.read_back(&frame.image).unwrap();
    let mut rng = Rng::new(5);
    let upstream: Vec<f32> = (0..cam.pixels() * OUT_STRIDE)
        .map(|_| (rng.f64() as f32 - 0.5) * 1e-2)
        .collect();
    let upstream = gpu.upload("upstream", &upstream).unwrap();
    let grads = r
        .backward(gpu, &gg, &frame, &upstream, r.best_accumulation())
        .unwrap();
    let losses = LossKernels::new(gpu).unwrap();
    let scratch = LossScratch::new(gpu, cam.pixels()).unwrap();
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    losses
        .record_flatten(
            gpu,
            &mut enc,
            &cam,
            &gg.buffer,
            (gg.len, g.stride() as u32),
            &frame.tile_counts,
            &grads,
            100.0,
            &scratch,
        )
        .unwrap();
    let mut adam = GpuAdam::new(gpu, g.data.len(), g.stride(), 1e-15).unwrap();
    let lr: Vec<f32> = (0..g.stride()).map(|k| 1e-3 * (1 + k % 5) as f32).collect();
    adam.set_learning_rates(gpu, &lr);
    adam.record_step(gpu, &mut enc, &gg.buffer, &grads, g.data.len())
        .unwrap();
    gpu.queue.submit([enc.finish()]);
    let grads = gpu.read_back(&grads).unwrap();
    let stepped = gpu.read_back(&gg.buffer).unwrap();
    (image, grads, stepped)
}

#[test]
fn a_state_past_the_binding_limit_renders_and_steps_window_by_window() {
    let windowed = windowed_gpu();
    let g = scene(&mut Rng::new(41), &camera(), 3000, 3);
    let bytes = (g.data.len() * 4) as u64;
    let per = records_per_window(&windowed, g.stride());
    assert!(bytes > 2 * LIMIT, "{bytes} bytes of records");
    assert!(
        (per as usize) < g.len() / 2,
        "{per} records a window: expected three windows"
    );
    // Bound whole, the records would be refused on this device.
    assert!(matches!(
        windowed.storage::<f32>("whole", g.data.len()),
        Err(GpuError::TooLarge { .. })
    ));
    let shared = splat_scene::gpu();
    assert!(records_per_window(shared, g.stride()) as usize >= g.len());
    let (image_w, grads_w, stepped_w) = one_step(&windowed, &g);
    let (image_s, grads_s, stepped_s) = one_step(shared, &g);
    // The forward pass is the same arithmetic in the same order: bit for bit.
    assert!(
        image_w
            .iter()
            .zip(&image_s)
            .all(|(a, b)| a.to_bits() == b.to_bits()),
        "the windowed render differs"
    );
    // The backward pass adds per-pixel contributions with atomics, whose order varies from run
    // to run: equal to float rounding.
    let scale = max_abs(&grads_s);
    assert!(scale > 0.0);
    let worst = grads_w
        .iter()
        .zip(&grads_s)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst <= 1e-4 * scale,
        "gradients differ by {worst} (scale {scale})"
    );
    // Every window's records were stepped, the last one's included.
    let stride = g.stride();
    let last = (g.len() - 1) * stride;
    assert!(
        (0..stride).any(|k| stepped_w[last + k] != g.data[last + k]),
        "the last window was not stepped"
    );
    let worst = stepped_w
        .iter()
        .zip(&stepped_s)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst <= 1e-5, "Adam steps differ by {worst}");
}

#[test]
fn training_with_more_records_than_one_binding_holds_raises_held_out_psnr() {
    let windowed = windowed_gpu();
    let (dir, capture, cloud) = plane_capture::opened_capture(6, 64, 48);
    let mut opts = TrainOptions::fast();
    opts.iterations = 150;
    opts.max_size = 64;
    opts.sh_degree = 3;
    opts.test_every = 3;
    opts.log_every = 25;
    opts.checkpoint_every = 0;
    // No densification: the per-Gaussian buffers must stay under the lowered limit.
    opts.densify.from = 1000;
    opts.densify.opacity_reset_every = 0;
    opts.loss.depth_normal_from = 100;
    opts.loss.multiview_from = 1000;
    let stride = comvs_worker::splat::gaussians::stride(3);
    assert!(
        (records_per_window(&windowed, stride) as usize) < cloud.positions.len(),
        "{} points fit one window",
        cloud.positions.len()
    );
    let out = dir.path().join("train");
    let result = train(
        &windowed,
        &capture,
        &opts,
        &[],
        Start::Init(Some(&cloud)),
        &out,
        None,
        &mut |_, _| {},
        &mut |_| {},
    )
    .unwrap();
    let m = &result.metrics;
    eprintln!(
        "windowed: {} splats, SH 3, held-out PSNR {:.2} -> {:.2} dB",
        m.splats, m.held_out_psnr_initial, m.held_out_psnr
    );
    assert!(m.splats * stride * 4 > LIMIT as usize);
    assert!(
        m.held_out_psnr > m.held_out_psnr_initial + 3.0 && m.held_out_psnr > 22.0,
        "{:.2} -> {:.2}",
        m.held_out_psnr_initial,
        m.held_out_psnr
    );
}
