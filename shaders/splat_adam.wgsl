// One Adam step (Kingma & Ba) over the flat Gaussian records, one thread per float:
//   m = b1 m + (1 - b1) g,  v = b2 v + (1 - b2) g^2,
//   p -= lr[field] * (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps).
// Non-finite gradients count as zero, so one bad splat cannot poison its moments.
// CPU twin: worker/src/splat/adam.rs (the same operations in the same order).
#include "common/dispatch.wgsl"
#include "common/finite.wgsl"

// Mirrors `AdamParams` in worker/src/splat/optimizer.rs.
struct AdamParams {
    // Floats to update (live records x stride) and the record stride.
    n: u32,
    stride: u32,
    _pad0: u32,
    _pad1: u32,
    beta1: f32,
    beta2: f32,
    eps: f32,
    // 1 - beta1^t and 1 - beta2^t.
    bias1: f32,
    bias2: f32,
    _pad2: f32,
    _pad3: f32,
    _pad4: f32,
}

@group(0) @binding(0) var<uniform> adam: AdamParams;
// Learning rate per field of a record (stride entries).
@group(0) @binding(1) var<storage, read> lr: array<f32>;
@group(0) @binding(2) var<storage, read> grads: array<f32>;
@group(0) @binding(3) var<storage, read_write> values: array<f32>;
@group(0) @binding(4) var<storage, read_write> m: array<f32>;
@group(0) @binding(5) var<storage, read_write> v: array<f32>;

const WORKGROUP: u32 = 256u;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let i = linear_index(wid, nwg, lid, WORKGROUP);
    if i >= adam.n {
        return;
    }
    var g = grads[i];
    if !is_finite(g) {
        g = 0.0;
    }
    let mi = adam.beta1 * m[i] + (1.0 - adam.beta1) * g;
    let vi = adam.beta2 * v[i] + (1.0 - adam.beta2) * g * g;
    m[i] = mi;
    v[i] = vi;
    let mh = mi / adam.bias1;
    let vh = vi / adam.bias2;
    values[i] -= lr[i % adam.stride] * mh / (sqrt(vh) + adam.eps);
}
