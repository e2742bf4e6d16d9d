// sort_radix_histogram.wgsl for CPU drivers (lavapipe) with one fixed subgroup size SG: the
// same digit counts of one block of 256 keys, by one subgroup and without workgroup memory,
// atomics or barriers (on lavapipe each is a loop over lanes or a pass over the workgroup).
// Each lane counts its 256 / SG keys in eight registers of two 16-bit counters (digits 2k
// and 2k + 1 in pairs[k]), branch-free; the subgroup sums the registers by constant-lane
// broadcasts (a block's count, at most 256, fits 16 bits) and lane l writes digits
// l, l + SG, ... One workgroup of SG invocations per block (gpu/sort.rs launches them).
#include "common/radix.wgsl"
#include "common/lanes.wgsl"

@group(0) @binding(0) var<uniform> params: RadixParams;
@group(0) @binding(1) var<storage, read> keys: array<u32>;
@group(0) @binding(2) var<storage, read_write> hist: array<u32>;

const KEYS_PER_LANE: u32 = RADIX_WORKGROUP / SG;
const DIGITS_PER_LANE: u32 = RADIX_DIGITS / SG;

@compute @workgroup_size(SG)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    let block = wid.y * nwg.x + wid.x;
    if block >= params.n_blocks {
        return;
    }
    var pairs = array<u32, 8>();
    for (var j = 0u; j < KEYS_PER_LANE; j++) {
        let i = block * RADIX_WORKGROUP + j * SG + lane;
        // Past the end: read a real key (the sort has n >= 2) and count nothing.
        let digit = radix_digit(keys[min(i, params.n - 1u)], params.shift);
        let one = select(0u, 1u << (16u * (digit & 1u)), i < params.n);
        let pair = digit >> 1u;
        for (var k = 0u; k < 8u; k++) {
            pairs[k] += select(0u, one, pair == k);
        }
    }
    for (var k = 0u; k < 8u; k++) {
        pairs[k] = sum_over_lanes(pairs[k]);
    }
    for (var j = 0u; j < DIGITS_PER_LANE; j++) {
        let d = lane + j * SG;
        hist[d * params.n_blocks + block] = (pairs[d >> 1u] >> (16u * (d & 1u))) & 0xffffu;
    }
}
