// Tile counts in depth order (input of the exclusive scan that gives each Gaussian's first
// intersection slot), plus one trailing 0 so the scan's last entry is the total.
#include "common/dispatch.wgsl"
#include "common/tiles.wgsl"


@group(0) @binding(0) var<uniform> params: CountParams;
@group(0) @binding(1) var<storage, read> depth_order: array<u32>;
@group(0) @binding(2) var<storage, read> tile_counts: array<u32>;
@group(0) @binding(3) var<storage, read_write> sorted_counts: array<u32>;

const WORKGROUP: u32 = 256u;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let s = linear_index(wid, nwg, lid, WORKGROUP);
    if s < params.n {
        sorted_counts[s] = tile_counts[depth_order[s]];
    } else if s == params.n {
        sorted_counts[s] = 0u;
    }
}
