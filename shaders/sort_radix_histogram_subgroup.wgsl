// sort_radix_histogram.wgsl for CPU drivers (lavapipe) with one fixed subgroup size SG: the
// same digit counts of one block of 256 keys, by one subgroup and without workgroup memory,
// atomics or barriers (on lavapipe each is a loop over lanes or a pass over the workgroup).
// Each lane counts its 256 / SG keys in two vector registers of packed 16-bit counters,
// branch-free; the subgroup sums the registers by constant-lane broadcasts (a block's count,
// at most 256, fits 16 bits) and lane l writes digits l, l + SG, ... One workgroup of SG invocations per block (gpu/sort.rs launches them).
#include "common/radix.wgsl"
#include "common/dispatch.wgsl"
#include "common/lanes.wgsl"

@group(0) @binding(0) var<uniform> params: RadixParams;
@group(0) @binding(1) var<storage, read> keys: array<u32>;
@group(0) @binding(2) var<storage, read_write> hist: array<u32>;

const KEYS_PER_LANE: u32 = RADIX_WORKGROUP / SG;
const DIGITS_PER_LANE: u32 = RADIX_DIGITS / SG;
// A key past the end gets this digit, which no counter counts.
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
    // The lane's keys by digit, in packed 16-bit counters (common/lanes.wgsl): registers,
    // not an array, since on lavapipe a private array indexed per lane goes through memory.
    var low = vec4<u32>(0u);
    var high = vec4<u32>(0u);
    for (var j = 0u; j < KEYS_PER_LANE; j++) {
        let i = block * RADIX_WORKGROUP + j * SG + lane;
        // Past the end: read a real key (the sort has n >= 2) and count nothing.
        let digit = radix_digit(keys[min(i, params.n - 1u)], params.shift);
        add_packed(select(NO_DIGIT, digit, i < params.n), &low, &high);
    }
    // The block's counts: a sum over the lanes per register (at most 256 each, no carry).
    low = vec4<u32>(
        sum_over_lanes(low.x),
        sum_over_lanes(low.y),
        sum_over_lanes(low.z),
        sum_over_lanes(low.w),
    );
    high = vec4<u32>(
        sum_over_lanes(high.x),
        sum_over_lanes(high.y),
        sum_over_lanes(high.z),
        sum_over_lanes(high.w),
    );
    for (var j = 0u; j < DIGITS_PER_LANE; j++) {
        let d = lane + j * SG;
        hist[d * params.n_blocks + block] = packed(d, low, high);
    }
}
