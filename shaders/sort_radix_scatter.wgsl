// Moves each key/value pair of a block to its stable position for one 4-bit digit: the block's
// scanned offset for that digit plus the number of earlier keys in the block with that digit.
// The per-digit ranks come from one exclusive scan of one-hot counters packed 8 bits per digit
// (four digits per u32): an exclusive rank within 256 keys is at most 255, so no field
// overflows, and the packed sums are exact modulo 2^32.
#include "common/radix.wgsl"
#include "common/dispatch.wgsl"

@group(0) @binding(0) var<uniform> params: RadixParams;
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> values_in: array<u32>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(5) var<storage, read_write> values_out: array<u32>;

var<workgroup> tmp: array<vec4<u32>, 256>;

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
    var digit = 0u;
    var own = vec4<u32>(0u);
    if valid {
        key = keys_in[i];
        digit = radix_digit(key, params.shift);
        own[digit / 4u] = 1u << (8u * (digit % 4u));
    }
    tmp[lid] = own;
    workgroupBarrier();
    for (var off = 1u; off < RADIX_WORKGROUP; off = off << 1u) {
        var add = vec4<u32>(0u);
        if lid >= off {
            add = tmp[lid - off];
        }
        workgroupBarrier();
        tmp[lid] += add;
        workgroupBarrier();
    }
    if valid {
        let before = tmp[lid] - own;
        let rank = (before[digit / 4u] >> (8u * (digit % 4u))) & 255u;
        let dst = offsets[digit * params.n_blocks + block] + rank;
        keys_out[dst] = key;
        values_out[dst] = values_in[i];
    }
}
