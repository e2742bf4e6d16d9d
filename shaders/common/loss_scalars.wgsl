// The loss scalars every loss kernel adds to (binding 1; one slot per term, f32 bits summed
// by compare-exchange, read back every few iterations) and a workgroup sum so each workgroup
// adds once. Kernels including this file use 256-thread workgroups and call
// `loss_reduce_add` from every invocation (it has barriers: no early return before it).
@group(0) @binding(1) var<storage, read_write> scalars: array<atomic<u32>>;

// Slots of `scalars` (worker/src/splat/losses/mod.rs `SCALARS` names them).
const SLOT_L1: u32 = 0u;
const SLOT_SSIM: u32 = 1u;
const SLOT_DEPTH: u32 = 2u;
const SLOT_DEPTH_NORMAL: u32 = 3u;
const SLOT_FLATTEN: u32 = 4u;
const SLOT_VISIBLE: u32 = 5u;
const SLOT_MSE: u32 = 6u;
const SLOT_MULTIVIEW_GEOMETRIC: u32 = 7u;
const SLOT_MULTIVIEW_PHOTOMETRIC: u32 = 8u;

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

