// L_pm, one invocation per pixel: |D - D*| where the target D* is valid (> 0) and the rendered
// unbiased depth D is positive, over the target's valid pixels; its gradient is added to the
// depth channel. CPU twin: splat::losses::reference::depth_loss.
#include "common/loss.wgsl"

const OUT_STRIDE: u32 = 12u;
const DEPTH: u32 = 8u;

@group(0) @binding(2) var<storage, read> image: array<f32>;
@group(0) @binding(3) var<storage, read> target_depth: array<f32>;
@group(0) @binding(4) var<storage, read_write> grad_image: array<f32>;

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    var l = 0.0;
    if gid.x < loss.width && gid.y < loss.height {
        let p = gid.y * loss.width + gid.x;
        let t = target_depth[p];
        let d = image[p * OUT_STRIDE + DEPTH];
        if t > 0.0 && d > 0.0 {
            l = abs(d - t) * loss.inv_depth_count;
            grad_image[p * OUT_STRIDE + DEPTH] += loss.w_depth * sign(d - t) * loss.inv_depth_count;
        }
    }
    loss_reduce_add(SLOT_DEPTH, lid, l);
}
