//! Kernels for CPU drivers that work a subgroup at a time: `shaders/common/lanes.wgsl` holds
//! sums over a subgroup's lanes written as constant-lane broadcasts, for subgroups of
//! `SG` lanes. On lavapipe a shared-memory load is a loop over the subgroup's lanes, a barrier
//! a pass over the workgroup and a `subgroupAdd` a scalar loop with a branch a lane, while a
//! broadcast from a constant lane is one vector shuffle; so the radix sort's scatter and
//! histogram and the scan's blocks have subgroup variants built on these sums. The file holds
//! the text for 8 lanes (valid WGSL as it stands); [`compose`] writes it for the device's size.

use super::{Gpu, GpuError, shader};

/// The included file every subgroup kernel takes its lane count and lane sums from.
pub const LANES_FILE: &str = "common/lanes.wgsl";

/// The subgroup size the subgroup kernels are built for on this device: a CPU device's one
/// subgroup size, where it divides the radix sort's 16 digits. A GPU's shared memory is fast
/// and its subgroup size may vary between dispatches, so it keeps the workgroup kernels.
pub fn broadcast_lanes(gpu: &Gpu) -> Option<u32> {
    let (lo, hi) = (gpu.adapter.subgroup_min_size, gpu.adapter.subgroup_max_size);
    (gpu.is_cpu()
        && gpu.features.contains(wgpu::Features::SUBGROUP)
        && lo == hi
        && matches!(lo, 4 | 8 | 16))
    .then_some(lo)
}

/// `return t(0) + t(1) + ... ;` over `lanes` lanes.
fn lane_sum(lanes: u32, term: impl Fn(u32) -> String) -> String {
    let terms: Vec<String> = (0..lanes).map(term).collect();
    format!("return {};", terms.join(" + "))
}

/// The packed counters of [`lanes_wgsl`]'s `count_lanes`, which do not depend on the lanes.
const PACKED: &str =
    "// Sixteen 16-bit counters in two vectors: counter 2k + h in bits 16h of component k % 4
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
";

/// `common/lanes.wgsl` for subgroups of `lanes` lanes (what the file holds for 8).
pub fn lanes_wgsl(lanes: u32) -> String {
    let before = lane_sum(lanes, |k| {
        format!("select(0u, subgroupBroadcast(x, {k}u), {k}u < lane)")
    });
    let all = lane_sum(lanes, |k| format!("subgroupBroadcast(x, {k}u)"));
    let count: String = (0..lanes)
        .map(|k| {
            format!(
                "    y = subgroupBroadcast(x, {k}u);\n    \
                 before += u32(y == x && {k}u < lane);\n    \
                 add_packed(y, low, high);\n"
            )
        })
        .collect();
    format!(
        "// Sums over the lanes of one subgroup of SG invocations by constant-lane broadcasts \
         (gpu/lanes.rs\n\
         // writes this file for the device's subgroup size; the text here is the one for 8).\n\
         \n\
         const SG: u32 = {lanes}u;\n\
         \n\
         // Sum of x over the earlier lanes.\n\
         fn sum_before_lane(x: u32, lane: u32) -> u32 {{\n    {before}\n}}\n\
         \n\
         // Sum of x over every lane.\n\
         fn sum_over_lanes(x: u32) -> u32 {{\n    {all}\n}}\n\
         \n\
         {PACKED}\
         \n\
         // Every lane's x (< 16) added to the packed counters; returns the earlier lanes whose x\n\
         // equals this lane's. One broadcast a lane serves both.\n\
         fn count_lanes(x: u32, lane: u32, low: ptr<function, vec4<u32>>, \
         high: ptr<function, vec4<u32>>) -> u32 {{\n    \
         var before = 0u;\n    \
         var y = 0u;\n\
         {count}    \
         return before;\n\
         }}\n"
    )
}

/// Kernel `name` composed for subgroups of `lanes` (4, 8 or 16) lanes: its include of
/// [`LANES_FILE`] replaced by [`lanes_wgsl`].
pub fn compose(name: &'static str, lanes: u32) -> Result<String, GpuError> {
    let bad = |message: String| GpuError::Shader {
        name: name.into(),
        message,
    };
    if !matches!(lanes, 4 | 8 | 16) {
        return Err(bad(format!("subgroups of {lanes} lanes (4, 8 or 16 only)")));
    }
    let source = shader::compose(name).map_err(|e| bad(e.to_string()))?;
    let file = shader::source(LANES_FILE).ok_or_else(|| bad(format!("no {LANES_FILE}")))?;
    if source.matches(file).count() != 1 {
        return Err(bad(format!("expected one include of {LANES_FILE}")));
    }
    Ok(source.replace(file, &lanes_wgsl(lanes)))
}
