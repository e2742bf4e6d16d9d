// L_s, first pass, one invocation per Gaussian: counts the visible Gaussians (those with a
// tile in this view) and sums their smallest scale, for the mean the second pass divides by.
#include "common/loss.wgsl"
#include "common/dispatch.wgsl"
#include "common/window.wgsl"

const LOG_SCALE: u32 = 7u;
const WORKGROUP: u32 = 256u;

@group(0) @binding(2) var<storage, read> records: array<f32>;
@group(0) @binding(3) var<storage, read> tile_counts: array<u32>;
@group(0) @binding(4) var<uniform> window: RecordWindow;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    // Local record j of the window (`records`), Gaussian window.first + j.
    let j = linear_index(wid, nwg, lid, WORKGROUP);
    var visible = 0.0;
    var s_min = 0.0;
    if j < window.count && tile_counts[window.first + j] > 0u {
        let b = j * loss.record_stride + LOG_SCALE;
        visible = 1.0;
        s_min = exp(min(records[b], min(records[b + 1u], records[b + 2u])));
    }
    loss_reduce_add(SLOT_VISIBLE, lid, visible);
    loss_reduce_add(SLOT_FLATTEN, lid, s_min);
}
