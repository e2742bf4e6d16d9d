// The uniform of the single-view loss kernels (binding 0) and the loss scalars (binding 1,
// common/loss_scalars.wgsl). Kernels including this file declare their other bindings from
// 2 on.
#include "common/loss_scalars.wgsl"

// Mirrors `LossParams` in worker/src/splat/losses/mod.rs.
struct LossParams {
    width: u32,
    height: u32,
    // Live Gaussians (per-Gaussian terms).
    n_gaussians: u32,
    record_stride: u32,
    // λ of L_rgb's SSIM part, and each term's weight (0 = off).
    dssim: f32,
    w_rgb: f32,
    w_depth: f32,
    w_depth_normal: f32,
    w_flatten: f32,
    // 1 / valid pixels of the depth target.
    inv_depth_count: f32,
    _pad0: f32,
    _pad1: f32,
    // fx, fy, cx, cy of the render.
    k: vec4<f32>,
}

@group(0) @binding(0) var<uniform> loss: LossParams;

// The camera ray K^-1 [u + 0.5, v + 0.5, 1].
fn loss_ray(x: i32, y: i32) -> vec3<f32> {
    return vec3<f32>((f32(x) + 0.5 - loss.k.z) / loss.k.x, (f32(y) + 0.5 - loss.k.w) / loss.k.y, 1.0);
}
