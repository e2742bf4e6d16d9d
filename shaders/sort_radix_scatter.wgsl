// Moves each key/value pair of a block to its stable position for one 4-bit digit: the block's
// scanned offset for that digit plus the number of earlier keys in the block with that digit.
//
// The rank inside the block takes three barriers, not the log2(256) rounds of a parallel
// scan (two barriers each; on a CPU driver every barrier costs a pass over the whole
// workgroup, and the scan made this kernel ten times the histogram's cost). The block is
// cut into 16 segments of 16 keys:
//   1. thread (segment s, digit d) counts the keys of s with digit d;
//   2. thread (s, d) sums those counts over the segments before s;
//   3. each key's rank is that sum for its digit plus the keys before it in its own segment
//      with the same digit (at most 15 reads).
#include "common/radix.wgsl"
#include "common/dispatch.wgsl"

@group(0) @binding(0) var<uniform> params: RadixParams;
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> values_in: array<u32>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(5) var<storage, read_write> values_out: array<u32>;

const SEGMENT: u32 = 16u;
// A key past the end gets this digit, which no real digit equals.
const NO_DIGIT: u32 = 16u;

var<workgroup> digits: array<u32, 256>;
// counts[s * 16 + d]: keys of segment s with digit d; before[s * 16 + d]: the same summed
// over the segments before s.
var<workgroup> counts: array<u32, 256>;
var<workgroup> before: array<u32, 256>;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let i = linear_index(wid, nwg, lid, RADIX_WORKGROUP);
    let block = i / RADIX_WORKGROUP;
    let valid = i < params.n;
    var key = 0u;
    var digit = NO_DIGIT;
    if valid {
        key = keys_in[i];
        digit = radix_digit(key, params.shift);
    }
    digits[lid] = digit;
    workgroupBarrier();

    // 1. Thread lid = s * 16 + d counts digit d in segment s.
    let s = lid / RADIX_DIGITS;
    let d = lid % RADIX_DIGITS;
    var count = 0u;
    for (var j = 0u; j < SEGMENT; j++) {
        count += u32(digits[s * SEGMENT + j] == d);
    }
    counts[lid] = count;
    workgroupBarrier();

    // 2. The same digit's counts over the earlier segments.
    var sum = 0u;
    for (var t = 0u; t < s; t++) {
        sum += counts[t * RADIX_DIGITS + d];
    }
    before[lid] = sum;
    workgroupBarrier();

    // 3. Rank = earlier segments + earlier keys of this segment with the same digit.
    if valid {
        let seg = lid / SEGMENT;
        var rank = before[seg * RADIX_DIGITS + digit];
        for (var j = seg * SEGMENT; j < lid; j++) {
            rank += u32(digits[j] == digit);
        }
        let dst = offsets[digit * params.n_blocks + block] + rank;
        keys_out[dst] = key;
        values_out[dst] = values_in[i];
    }
}
