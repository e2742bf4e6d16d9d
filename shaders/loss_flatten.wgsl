// L_s, second pass, one invocation per visible Gaussian: L_s = mean over the visible ones of
// their smallest scale s = exp(log s); dL/dlog s = w_flatten s / visible, added to the
// parameter gradients (after the rasterizer's backward wrote them). The smallest axis is the
// first on ties, as the rasterizer's shortest_axis.
#include "common/loss.wgsl"
#include "common/dispatch.wgsl"
#include "common/window.wgsl"

const LOG_SCALE: u32 = 7u;
const WORKGROUP: u32 = 256u;

@group(0) @binding(2) var<storage, read> records: array<f32>;
@group(0) @binding(3) var<storage, read> tile_counts: array<u32>;
@group(0) @binding(4) var<storage, read_write> grads: array<f32>;
@group(0) @binding(5) var<uniform> window: RecordWindow;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    // Local record j of the window (`records`, `grads`), Gaussian window.first + j.
    let j = linear_index(wid, nwg, lid, WORKGROUP);
    if j >= window.count || tile_counts[window.first + j] == 0u {
        return;
    }
    let visible = bitcast<f32>(atomicLoad(&scalars[SLOT_VISIBLE]));
    let b = j * loss.record_stride + LOG_SCALE;
    var k = 0u;
    if records[b + 1u] < records[b] {
        k = 1u;
    }
    if records[b + 2u] < records[b + k] {
        k = 2u;
    }
    grads[b + k] += loss.w_flatten * exp(records[b + k]) / max(visible, 1.0);
}
