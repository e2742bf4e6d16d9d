// Per-tile [start, end) ranges in the tile-sorted intersection list (ranges cleared to 0 first,
// so tiles without intersections stay empty). Keys >= n_tiles are emit padding, skipped.
#include "common/dispatch.wgsl"
#include "common/tiles.wgsl"


@group(0) @binding(0) var<uniform> params: CountParams;
@group(0) @binding(1) var<storage, read> tile_keys: array<u32>;
@group(0) @binding(2) var<storage, read_write> ranges: array<u32>;

const WORKGROUP: u32 = 256u;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let j = linear_index(wid, nwg, lid, WORKGROUP);
    if j >= params.n {
        return;
    }
    let t = tile_keys[j];
    if t >= params.n_tiles {
        // Padding from splat_emit.wgsl (never expected; sorted after every tile).
        return;
    }
    if j == 0u || tile_keys[j - 1u] != t {
        ranges[2u * t] = j;
    }
    if j + 1u == params.n || tile_keys[j + 1u] != t {
        ranges[2u * t + 1u] = j + 1u;
    }
}
