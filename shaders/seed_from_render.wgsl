// Mutual supervision's PatchMatch seeds, made where the render lies (worker/src/mutual.rs;
// CPU twin `seed_from_render` there): per pixel of a rendered frame, the seeded plane (the
// alpha-blended normal made unit length, the depth D/(-N.r)) where the opacity reaches
// min_alpha, the depth is inside the view's range and the normal has a length, else
// (0, 0, 0, -1); the cost 1 - alpha decides whether the other views' geometric term may
// compare with it (source_depth: the depth where the cost is <= max_cost, else 0).
// counts[2 slot] and counts[2 slot + 1] count the seeded and the trusted pixels.

// Mirrors `SeedParams` in worker/src/mutual.rs.
struct SeedParams {
    pixels: u32,
    // The view's pair of counters.
    slot: u32,
    min_alpha: f32,
    max_cost: f32,
    depth_lo: f32,
    depth_hi: f32,
    _pad1: f32,
    _pad2: f32,
}

// The frame's layout (worker/src/splat/render: OUT_STRIDE, channel).
const OUT_STRIDE: u32 = 12u;
const ALPHA: u32 = 3u;
const NORMAL: u32 = 4u;
const DEPTH: u32 = 8u;
const WORKGROUP: u32 = 256u;

@group(0) @binding(0) var<uniform> params: SeedParams;
@group(0) @binding(1) var<storage, read> image: array<f32>;
@group(0) @binding(2) var<storage, read_write> planes: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> source_depth: array<f32>;
@group(0) @binding(4) var<storage, read_write> counts: array<atomic<u32>>;

#include "common/dispatch.wgsl"
#include "common/finite.wgsl"

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let p = linear_index(wid, nwg, lid, WORKGROUP);
    if p >= params.pixels {
        return;
    }
    let o = p * OUT_STRIDE;
    var d = image[o + DEPTH];
    if !(is_finite(d) && d > 0.0) {
        d = 0.0;
    }
    let a = image[o + ALPHA];
    let n = vec3<f32>(image[o + NORMAL], image[o + NORMAL + 1u], image[o + NORMAL + 2u]);
    let len = sqrt(n.x * n.x + n.y * n.y + n.z * n.z);
    planes[p] = vec4<f32>(0.0, 0.0, 0.0, -1.0);
    source_depth[p] = 0.0;
    if !(a >= params.min_alpha && d > 0.0 && d >= params.depth_lo && d <= params.depth_hi) {
        return;
    }
    if !(is_finite(len) && len > 1e-6) {
        return;
    }
    planes[p] = vec4<f32>(n / len, d);
    atomicAdd(&counts[2u * params.slot], 1u);
    let cost = clamp(1.0 - a, 0.0, 1.0);
    if cost <= params.max_cost {
        source_depth[p] = d;
        atomicAdd(&counts[2u * params.slot + 1u], 1u);
    }
}
