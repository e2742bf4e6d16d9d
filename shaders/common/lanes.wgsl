// Sums over the lanes of one subgroup of SG invocations by constant-lane broadcasts (gpu/lanes.rs
// writes this file for the device's subgroup size; the text here is the one for 8).

const SG: u32 = 8u;

// Sum of x over the earlier lanes.
fn sum_before_lane(x: u32, lane: u32) -> u32 {
    return select(0u, subgroupBroadcast(x, 0u), 0u < lane) + select(0u, subgroupBroadcast(x, 1u), 1u < lane) + select(0u, subgroupBroadcast(x, 2u), 2u < lane) + select(0u, subgroupBroadcast(x, 3u), 3u < lane) + select(0u, subgroupBroadcast(x, 4u), 4u < lane) + select(0u, subgroupBroadcast(x, 5u), 5u < lane) + select(0u, subgroupBroadcast(x, 6u), 6u < lane) + select(0u, subgroupBroadcast(x, 7u), 7u < lane);
}

// Sum of x over every lane.
fn sum_over_lanes(x: u32) -> u32 {
    return subgroupBroadcast(x, 0u) + subgroupBroadcast(x, 1u) + subgroupBroadcast(x, 2u) + subgroupBroadcast(x, 3u) + subgroupBroadcast(x, 4u) + subgroupBroadcast(x, 5u) + subgroupBroadcast(x, 6u) + subgroupBroadcast(x, 7u);
}

// Sixteen 16-bit counters in two vectors: counter 2k + h in bits 16h of component k % 4
// of low (k < 4) or high. Adds one to counter x (x >= 16 counts nothing).
fn add_packed(x: u32, low: ptr<function, vec4<u32>>, high: ptr<function, vec4<u32>>) {
    let one = vec4<u32>(1u << (16u * (x & 1u)));
    let pair = vec4<u32>(x >> 1u);
    *low += select(vec4<u32>(0u), one, pair == vec4<u32>(0u, 1u, 2u, 3u));
    *high += select(vec4<u32>(0u), one, pair == vec4<u32>(4u, 5u, 6u, 7u));
}

// Counter x (< 16) of the packed counters.
fn packed(x: u32, low: vec4<u32>, high: vec4<u32>) -> u32 {
    let pair = x >> 1u;
    return (select(low[pair & 3u], high[pair & 3u], pair >= 4u) >> (16u * (x & 1u))) & 0xffffu;
}

// Every lane's x (< 16) added to the packed counters; returns the earlier lanes whose x
// equals this lane's. One broadcast a lane serves both.
fn count_lanes(x: u32, lane: u32, low: ptr<function, vec4<u32>>, high: ptr<function, vec4<u32>>) -> u32 {
    var before = 0u;
    var y = 0u;
    y = subgroupBroadcast(x, 0u);
    before += u32(y == x && 0u < lane);
    add_packed(y, low, high);
    y = subgroupBroadcast(x, 1u);
    before += u32(y == x && 1u < lane);
    add_packed(y, low, high);
    y = subgroupBroadcast(x, 2u);
    before += u32(y == x && 2u < lane);
    add_packed(y, low, high);
    y = subgroupBroadcast(x, 3u);
    before += u32(y == x && 3u < lane);
    add_packed(y, low, high);
    y = subgroupBroadcast(x, 4u);
    before += u32(y == x && 4u < lane);
    add_packed(y, low, high);
    y = subgroupBroadcast(x, 5u);
    before += u32(y == x && 5u < lane);
    add_packed(y, low, high);
    y = subgroupBroadcast(x, 6u);
    before += u32(y == x && 6u < lane);
    add_packed(y, low, high);
    y = subgroupBroadcast(x, 7u);
    before += u32(y == x && 7u < lane);
    add_packed(y, low, high);
    return before;
}
