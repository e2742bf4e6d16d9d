// sort_radix_scatter.wgsl for CPU drivers (lavapipe) with one fixed subgroup size SG: the same
// stable scatter of one 4-bit digit pass, by one subgroup per block of 256 keys and without
// workgroup memory, atomics or barriers (on lavapipe a shared-memory load is a loop over the
// subgroup's lanes and a barrier a pass over the workgroup, while a constant-lane broadcast
// is one vector shuffle). The subgroup walks its block SG keys at a time, in order, keeping
// the block's keys so far by digit in packed 16-bit counters (common/lanes.wgsl; the same
// in every lane): a key's rank in the block for its digit = that count + the earlier lanes
// of its step with the same digit, both from one broadcast of each lane's digit. One
// workgroup of SG invocations per block (gpu/sort.rs launches them).
#include "common/radix.wgsl"
#include "common/dispatch.wgsl"
#include "common/lanes.wgsl"

@group(0) @binding(0) var<uniform> params: RadixParams;
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> values_in: array<u32>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(5) var<storage, read_write> values_out: array<u32>;

const KEYS_PER_LANE: u32 = RADIX_WORKGROUP / SG;
// A key past the end gets this digit, which no counter counts and no real digit equals.
const NO_DIGIT: u32 = 16u;

@compute @workgroup_size(SG)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    // One workgroup per block: the folded 2-D launch's workgroup index.
    let block = linear_index(wid, nwg, 0u, 1u);
    if block >= params.n_blocks {
        return;
    }
    var low = vec4<u32>(0u);
    var high = vec4<u32>(0u);
    for (var j = 0u; j < KEYS_PER_LANE; j++) {
        let i = block * RADIX_WORKGROUP + j * SG + lane;
        let valid = i < params.n;
        // Past the end: read a real key (the sort has n >= 2), rank nothing.
        let key = keys_in[min(i, params.n - 1u)];
        let digit = select(NO_DIGIT, radix_digit(key, params.shift), valid);
        let before = packed(min(digit, RADIX_DIGITS - 1u), low, high);
        let rank = count_lanes(digit, lane, &low, &high);
        if valid {
            let dst = offsets[digit * params.n_blocks + block] + before + rank;
            keys_out[dst] = key;
            values_out[dst] = values_in[i];
        }
    }
}
