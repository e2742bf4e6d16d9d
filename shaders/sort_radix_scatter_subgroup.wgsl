// sort_radix_scatter.wgsl for CPU drivers (lavapipe) with one fixed subgroup size SG: the same
// stable scatter of one 4-bit digit pass, with the block's ranks from constant-lane subgroup
// broadcasts instead of shared-memory loops. On lavapipe a shared-memory load costs a pass
// over the subgroup's lanes and a constant-lane broadcast one vector shuffle, so the
// three-barrier kernel's ~46 loads per key become ~4 here.
//
// Each subgroup claims a slot of SG consecutive keys of the block (no API fixes which
// invocations form a subgroup, so the kernel does not assume it):
//   1. a key's rank among its slot's earlier keys with the same digit, and the slot's count
//      of each digit, from broadcasts of the slot's digits;
//   2. slot d < 16 sums digit d's counts over the slots before each slot, SG lanes sharing
//      the slots and an exclusive scan over the lanes by broadcasts;
//   3. rank in the block = that sum for the key's digit and slot + its rank in the slot.
// The lane sums and SG come from common/lanes.wgsl, which the host (gpu/lanes.rs) writes for
// the adapter's subgroup size.
#include "common/radix.wgsl"
#include "common/dispatch.wgsl"
#include "common/lanes.wgsl"

@group(0) @binding(0) var<uniform> params: RadixParams;
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> values_in: array<u32>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(5) var<storage, read_write> values_out: array<u32>;

const SLOTS: u32 = RADIX_WORKGROUP / SG;
// Digits counted by each lane in step 1, slots summed by each lane in step 2.
const DIGITS_PER_LANE: u32 = RADIX_DIGITS / SG;
const SLOTS_PER_LANE: u32 = SLOTS / SG;
// A key past the end gets this digit, which no real digit equals.
const NO_DIGIT: u32 = 16u;

// Zero at the start (WGSL zero-initialises workgroup memory).
var<workgroup> next_slot: atomic<u32>;
// counts[slot * 16 + d]: the slot's keys with digit d; after step 2, in place, the same
// summed over the slots before it.
var<workgroup> counts: array<u32, SLOTS * RADIX_DIGITS>;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    var claimed = 0u;
    if lane == 0u {
        claimed = atomicAdd(&next_slot, 1u);
    }
    let slot = subgroupBroadcast(claimed, 0u);
    let block = linear_index(wid, nwg, 0u, RADIX_WORKGROUP) / RADIX_WORKGROUP;
    let i = block * RADIX_WORKGROUP + slot * SG + lane;
    let valid = i < params.n;
    var key = 0u;
    var digit = NO_DIGIT;
    if valid {
        key = keys_in[i];
        digit = radix_digit(key, params.shift);
    }

    // 1. Rank in the slot; lane l counts digits l, l + SG, ...
    let rank = lanes_equal_before(digit, lane);
    for (var j = 0u; j < DIGITS_PER_LANE; j++) {
        let d = lane + j * SG;
        counts[slot * RADIX_DIGITS + d] = lanes_equal(digit, d);
    }
    workgroupBarrier();

    // 2. Slot d (< 16) turns digit d's counts into sums over the earlier slots: lane l takes
    //    slots l * SLOTS_PER_LANE .. (l + 1) * SLOTS_PER_LANE.
    if slot < RADIX_DIGITS {
        let first = lane * SLOTS_PER_LANE;
        var mine = 0u;
        for (var j = 0u; j < SLOTS_PER_LANE; j++) {
            mine += counts[(first + j) * RADIX_DIGITS + slot];
        }
        var run = sum_before_lane(mine, lane);
        for (var j = 0u; j < SLOTS_PER_LANE; j++) {
            let at = (first + j) * RADIX_DIGITS + slot;
            let c = counts[at];
            counts[at] = run;
            run += c;
        }
    }
    workgroupBarrier();

    // 3. Rank in the block, and the block's offset for the digit.
    if valid {
        let dst = offsets[digit * params.n_blocks + block] + counts[slot * RADIX_DIGITS + digit] + rank;
        keys_out[dst] = key;
        values_out[dst] = values_in[i];
    }
}
