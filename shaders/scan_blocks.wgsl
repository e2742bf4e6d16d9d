// Exclusive prefix sum of u32 values, in place, within blocks of 256 (Hillis-Steele in
// workgroup memory); each block's total goes to block_sums for the next level
// (worker/src/gpu/scan.rs runs the levels and scan_add.wgsl adds them back).
#include "common/dispatch.wgsl"
#include "common/scan.wgsl"


@group(0) @binding(0) var<uniform> params: ScanParams;
@group(0) @binding(1) var<storage, read_write> values: array<u32>;
@group(0) @binding(2) var<storage, read_write> block_sums: array<u32>;

const WORKGROUP: u32 = 256u;
var<workgroup> tmp: array<u32, 256>;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let i = linear_index(wid, nwg, lid, WORKGROUP);
    let block = i / WORKGROUP;
    var own = 0u;
    if i < params.n {
        own = values[i];
    }
    tmp[lid] = own;
    workgroupBarrier();
    for (var off = 1u; off < WORKGROUP; off = off << 1u) {
        var add = 0u;
        if lid >= off {
            add = tmp[lid - off];
        }
        workgroupBarrier();
        tmp[lid] += add;
        workgroupBarrier();
    }
    if i < params.n {
        values[i] = tmp[lid] - own;
    }
    if lid == WORKGROUP - 1u && block * WORKGROUP < params.n {
        block_sums[block] = tmp[lid];
    }
}
