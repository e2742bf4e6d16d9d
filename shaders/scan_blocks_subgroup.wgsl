// scan_blocks.wgsl for CPU drivers (lavapipe) with one fixed subgroup size SG: the same
// in-place exclusive scan of each block of 256 values and the block's total, by one subgroup
// without workgroup memory or barriers (Hillis-Steele's 8 rounds of shared-memory loads and
// 17 barriers are each a loop over lanes or a pass over the workgroup there). The subgroup
// walks its block SG values at a time: each lane's sum over the earlier lanes by
// constant-lane broadcasts, plus the running total of the values before. One workgroup of
// SG invocations per block (gpu/scan.rs launches them).
#include "common/scan.wgsl"
#include "common/dispatch.wgsl"
#include "common/lanes.wgsl"

@group(0) @binding(0) var<uniform> params: ScanParams;
@group(0) @binding(1) var<storage, read_write> values: array<u32>;
@group(0) @binding(2) var<storage, read_write> block_sums: array<u32>;

const BLOCK: u32 = 256u;

@compute @workgroup_size(SG)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    // One workgroup per block: the folded 2-D launch's workgroup index.
    let block = linear_index(wid, nwg, 0u, 1u);
    if block * BLOCK >= params.n {
        return;
    }
    var run = 0u;
    for (var j = 0u; j < BLOCK / SG; j++) {
        let i = block * BLOCK + j * SG + lane;
        let valid = i < params.n;
        // Past the end: read a real value and count nothing.
        let x = select(0u, values[min(i, params.n - 1u)], valid);
        let before = sum_before_lane(x, lane);
        if valid {
            values[i] = run + before;
        }
        run += subgroupBroadcast(before + x, SG - 1u);
    }
    if lane == 0u {
        block_sums[block] = run;
    }
}
