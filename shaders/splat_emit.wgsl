// Writes one (tile id, Gaussian id) intersection per overlapped tile, in depth order: Gaussian
// depth_order[s] owns the slots [offsets[s], offsets[s] + count). The stable sort by tile id
// that follows keeps the depth order inside each tile.
#include "common/dispatch.wgsl"

struct CountParams {
    n: u32,
    tiles_x: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: CountParams;
@group(0) @binding(1) var<storage, read> depth_order: array<u32>;
@group(0) @binding(2) var<storage, read> offsets: array<u32>;
@group(0) @binding(3) var<storage, read> tile_rect: array<u32>;
@group(0) @binding(4) var<storage, read_write> tile_keys: array<u32>;
@group(0) @binding(5) var<storage, read_write> tile_values: array<u32>;

const WORKGROUP: u32 = 256u;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let s = linear_index(wid, nwg, lid, WORKGROUP);
    if s >= params.n {
        return;
    }
    let g = depth_order[s];
    var slot = offsets[s];
    let end = offsets[s + 1u];
    let x0 = tile_rect[4u * g];
    let y0 = tile_rect[4u * g + 1u];
    let x1 = tile_rect[4u * g + 2u];
    let y1 = tile_rect[4u * g + 3u];
    for (var y = y0; y < y1; y++) {
        for (var x = x0; x < x1; x++) {
            if slot < end {
                tile_keys[slot] = y * params.tiles_x + x;
                tile_values[slot] = g;
            }
            slot++;
        }
    }
}
