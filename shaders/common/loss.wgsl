// What every loss kernel shares: its uniform, the loss scalars it adds to (one slot per
// term, f32 bits summed by compare-exchange, read back every few iterations), and a
// workgroup sum so each workgroup adds once. Kernels including this file declare their other
// bindings from 2 on, use 256-thread workgroups, and call `loss_reduce_add` from every
// invocation (it has barriers: no early return before it).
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
@group(0) @binding(1) var<storage, read_write> scalars: array<atomic<u32>>;

// Slots of `scalars` (worker/src/splat/losses/mod.rs `SCALARS` names them).
const SLOT_L1: u32 = 0u;
const SLOT_SSIM: u32 = 1u;
const SLOT_DEPTH: u32 = 2u;
const SLOT_DEPTH_NORMAL: u32 = 3u;
const SLOT_FLATTEN: u32 = 4u;
const SLOT_VISIBLE: u32 = 5u;
const SLOT_MSE: u32 = 6u;

var<workgroup> loss_partial: array<f32, 256>;

fn scalar_add(slot: u32, v: f32) {
    var old = atomicLoad(&scalars[slot]);
    loop {
        let r = atomicCompareExchangeWeak(&scalars[slot], old, bitcast<u32>(bitcast<f32>(old) + v));
        if r.exchanged {
            break;
        }
        old = r.old_value;
    }
}

// Sums `v` over the workgroup (256 invocations) and adds the sum to `slot`.
fn loss_reduce_add(slot: u32, lid: u32, v: f32) {
    loss_partial[lid] = v;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s >>= 1u) {
        if lid < s {
            loss_partial[lid] += loss_partial[lid + s];
        }
        workgroupBarrier();
    }
    if lid == 0u && loss_partial[0] != 0.0 {
        scalar_add(slot, loss_partial[0]);
    }
    workgroupBarrier();
}

// 8-bit RGBA packed little-endian in a u32 (the training images' device format) as RGB in [0, 1].
fn unpack_rgb(word: u32) -> vec3<f32> {
    return vec3<f32>(f32(word & 255u), f32((word >> 8u) & 255u), f32((word >> 16u) & 255u)) / 255.0;
}

// The camera ray K^-1 [u + 0.5, v + 0.5, 1].
fn loss_ray(x: i32, y: i32) -> vec3<f32> {
    return vec3<f32>((f32(x) + 0.5 - loss.k.z) / loss.k.x, (f32(y) + 0.5 - loss.k.w) / loss.k.y, 1.0);
}
