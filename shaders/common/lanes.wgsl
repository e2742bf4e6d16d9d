// Sums over the lanes of one subgroup of SG invocations by constant-lane broadcasts (gpu/lanes.rs
// writes this file for the device's subgroup size; the text here is the one for 8).

const SG: u32 = 8u;

// Earlier lanes whose x equals this lane's.
fn lanes_equal_before(x: u32, lane: u32) -> u32 {
    return u32(subgroupBroadcast(x, 0u) == x && 0u < lane) + u32(subgroupBroadcast(x, 1u) == x && 1u < lane) + u32(subgroupBroadcast(x, 2u) == x && 2u < lane) + u32(subgroupBroadcast(x, 3u) == x && 3u < lane) + u32(subgroupBroadcast(x, 4u) == x && 4u < lane) + u32(subgroupBroadcast(x, 5u) == x && 5u < lane) + u32(subgroupBroadcast(x, 6u) == x && 6u < lane) + u32(subgroupBroadcast(x, 7u) == x && 7u < lane);
}

// Lanes whose x is d.
fn lanes_equal(x: u32, d: u32) -> u32 {
    return u32(subgroupBroadcast(x, 0u) == d) + u32(subgroupBroadcast(x, 1u) == d) + u32(subgroupBroadcast(x, 2u) == d) + u32(subgroupBroadcast(x, 3u) == d) + u32(subgroupBroadcast(x, 4u) == d) + u32(subgroupBroadcast(x, 5u) == d) + u32(subgroupBroadcast(x, 6u) == d) + u32(subgroupBroadcast(x, 7u) == d);
}

// Sum of x over the earlier lanes.
fn sum_before_lane(x: u32, lane: u32) -> u32 {
    return select(0u, subgroupBroadcast(x, 0u), 0u < lane) + select(0u, subgroupBroadcast(x, 1u), 1u < lane) + select(0u, subgroupBroadcast(x, 2u), 2u < lane) + select(0u, subgroupBroadcast(x, 3u), 3u < lane) + select(0u, subgroupBroadcast(x, 4u), 4u < lane) + select(0u, subgroupBroadcast(x, 5u), 5u < lane) + select(0u, subgroupBroadcast(x, 6u), 6u < lane) + select(0u, subgroupBroadcast(x, 7u), 7u < lane);
}

// Sum of x over every lane.
fn sum_over_lanes(x: u32) -> u32 {
    return subgroupBroadcast(x, 0u) + subgroupBroadcast(x, 1u) + subgroupBroadcast(x, 2u) + subgroupBroadcast(x, 3u) + subgroupBroadcast(x, 4u) + subgroupBroadcast(x, 5u) + subgroupBroadcast(x, 6u) + subgroupBroadcast(x, 7u);
}
