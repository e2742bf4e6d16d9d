// The uniform of the two multi-view loss kernels (a reference view, the render being trained,
// against one of its source views) and their geometry helpers. CPU twins:
// splat::losses::reference::{multiview_geometric, multiview_photometric}.
#include "common/loss_scalars.wgsl"

// Mirrors `MultiviewParams` in worker/src/splat/losses/mod.rs.
struct MultiviewParams {
    width: u32,
    height: u32,
    src_width: u32,
    src_height: u32,
    // fx, fy, cx, cy of the reference and of the source.
    k_ref: vec4<f32>,
    k_src: vec4<f32>,
    // Rows of [R | t], reference camera to source camera.
    rt0: vec4<f32>,
    rt1: vec4<f32>,
    rt2: vec4<f32>,
    // Patch radius (3 for 7x7); pixel p is sampled when (p + sample_offset) % sample_stride == 0.
    radius: u32,
    sample_stride: u32,
    sample_offset: u32,
    _pad0: u32,
    // L_gc's error cap (px), L_pc's error bound (px), the two weights, 1 / samples.
    cap: f32,
    max_error: f32,
    w_geometric: f32,
    w_photometric: f32,
    inv_samples: f32,
    _pad1: f32,
    _pad2: f32,
    _pad3: f32,
}

@group(0) @binding(0) var<uniform> mv: MultiviewParams;

const MV_OUT_STRIDE: u32 = 12u;
const MV_NORMAL: u32 = 4u;
const MV_DISTANCE: u32 = 7u;
const MV_DEPTH: u32 = 8u;

fn mv_sampled(p: u32) -> bool {
    return (p + mv.sample_offset) % mv.sample_stride == 0u;
}

fn mv_ref_ray(x: u32, y: u32) -> vec3<f32> {
    return vec3<f32>((f32(x) + 0.5 - mv.k_ref.z) / mv.k_ref.x, (f32(y) + 0.5 - mv.k_ref.w) / mv.k_ref.y, 1.0);
}

fn mv_rotate(v: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(dot(mv.rt0.xyz, v), dot(mv.rt1.xyz, v), dot(mv.rt2.xyz, v));
}

// R^T v.
fn mv_rotate_back(v: vec3<f32>) -> vec3<f32> {
    return mv.rt0.xyz * v.x + mv.rt1.xyz * v.y + mv.rt2.xyz * v.z;
}

fn mv_t() -> vec3<f32> {
    return vec3<f32>(mv.rt0.w, mv.rt1.w, mv.rt2.w);
}

// Whether pixel-centre coordinates (u, v) can be sampled bilinearly in a w x h image.
fn mv_samplable(u: f32, v: f32, w: u32, h: u32) -> bool {
    let x = u - 0.5;
    let y = v - 0.5;
    return x >= 0.0 && y >= 0.0 && x < f32(w - 1u) && y < f32(h - 1u);
}
