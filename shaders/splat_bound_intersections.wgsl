// Bounded renders (no read-back of the intersection count, see Rasterizer::forward_bounded):
// the slots from the render's count up to the buffers' capacity get the padding key n_tiles,
// which sorts after every tile and which splat_tile_ranges.wgsl skips, and the count this
// render needed is max-ed into needed[slot] for the caller to read at its next sync point.
// splat_emit.wgsl writes the slots below min(count, capacity), so the two never overlap.
#include "common/dispatch.wgsl"

// Mirrors `BoundParams` in worker/src/splat/render/params.rs.
struct BoundParams {
    n_gaussians: u32,
    n_tiles: u32,
    capacity: u32,
    slot: u32,
}

@group(0) @binding(0) var<uniform> params: BoundParams;
@group(0) @binding(1) var<storage, read> offsets: array<u32>;
@group(0) @binding(2) var<storage, read_write> tile_keys: array<u32>;
@group(0) @binding(3) var<storage, read_write> tile_values: array<u32>;
@group(0) @binding(4) var<storage, read_write> needed: array<atomic<u32>>;

const WORKGROUP: u32 = 256u;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let j = linear_index(wid, nwg, lid, WORKGROUP);
    // offsets holds the exclusive scan of n + 1 counts: its last entry is the total.
    let total = offsets[params.n_gaussians];
    if j == 0u {
        atomicMax(&needed[params.slot], total);
    }
    if j >= params.capacity || j < total {
        return;
    }
    tile_keys[j] = params.n_tiles;
    tile_values[j] = 0u;
}
