// Densification statistics, one invocation per Gaussian after each backward pass: for every
// Gaussian visible in the view (it has a tile), the norm of its screen-space mean gradient in
// normalised device coordinates (3DGS's convention, so its threshold 2e-4 applies: d/dndc =
// d/dpixel * size / 2) is added to stats[3i], the norm of its summed per-pixel absolute
// gradient (AbsGS, in the same units) to stats[3i + 1] and 1 to stats[3i + 2]
// (`STATS_PER_SPLAT` in worker/src/splat/densify.rs).
#include "common/dispatch.wgsl"

// Mirrors `DensifyStatsParams` in worker/src/splat/densify.rs.
struct DensifyStatsParams {
    n: u32,
    _pad0: u32,
    half_width: f32,
    half_height: f32,
}

const PROJ_STRIDE: u32 = 16u;
const STATS_PER_SPLAT: u32 = 3u;
const WORKGROUP: u32 = 256u;

@group(0) @binding(0) var<uniform> params: DensifyStatsParams;
@group(0) @binding(1) var<storage, read> grad_projected: array<f32>;
@group(0) @binding(2) var<storage, read> tile_counts: array<u32>;
@group(0) @binding(3) var<storage, read_write> stats: array<f32>;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let i = linear_index(wid, nwg, lid, WORKGROUP);
    if i >= params.n || tile_counts[i] == 0u {
        return;
    }
    let o = i * PROJ_STRIDE;
    let ndc = vec2<f32>(params.half_width, params.half_height);
    let g = vec2<f32>(grad_projected[o], grad_projected[o + 1u]) * ndc;
    let g_abs = vec2<f32>(grad_projected[o + 14u], grad_projected[o + 15u]) * ndc;
    let s = STATS_PER_SPLAT * i;
    stats[s] += length(g);
    stats[s + 1u] += length(g_abs);
    stats[s + 2u] += 1.0;
}
