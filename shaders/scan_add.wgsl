// Adds each block's scanned offset (from the next scan level) to its 256 values.
#include "common/dispatch.wgsl"
#include "common/scan.wgsl"


@group(0) @binding(0) var<uniform> params: ScanParams;
@group(0) @binding(1) var<storage, read_write> values: array<u32>;
@group(0) @binding(2) var<storage, read> block_offsets: array<u32>;

const WORKGROUP: u32 = 256u;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let i = linear_index(wid, nwg, lid, WORKGROUP);
    if i < params.n {
        values[i] += block_offsets[i / WORKGROUP];
    }
}
