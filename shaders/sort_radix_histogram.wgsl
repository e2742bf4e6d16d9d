// Counts the 4-bit digits of one block of keys (one radix-sort pass).
#include "common/radix.wgsl"
#include "common/dispatch.wgsl"

@group(0) @binding(0) var<uniform> params: RadixParams;
@group(0) @binding(1) var<storage, read> keys: array<u32>;
@group(0) @binding(2) var<storage, read_write> hist: array<u32>;

var<workgroup> counts: array<atomic<u32>, 16>;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let i = linear_index(wid, nwg, lid, RADIX_WORKGROUP);
    let block = i / RADIX_WORKGROUP;
    if lid < RADIX_DIGITS {
        atomicStore(&counts[lid], 0u);
    }
    workgroupBarrier();
    if i < params.n {
        atomicAdd(&counts[radix_digit(keys[i], params.shift)], 1u);
    }
    workgroupBarrier();
    if lid < RADIX_DIGITS && block < params.n_blocks {
        hist[lid * params.n_blocks + block] = atomicLoad(&counts[lid]);
    }
}
