// RGBA8 (packed little-endian u32 per pixel) to grey f32 in [0, 1].
// CPU twin: mvs::pyramid::cpu::grey.
#include "common/dispatch.wgsl"
#include "common/image.wgsl"

const WORKGROUP_SIZE: u32 = 64u;

@group(0) @binding(0) var<uniform> dims: ImageDims;
@group(0) @binding(1) var<storage, read> rgba: array<u32>;
@group(0) @binding(2) var<storage, read_write> grey: array<f32>;

@compute @workgroup_size(64)
fn main(
    @builtin(workgroup_id) workgroup: vec3<u32>,
    @builtin(num_workgroups) num_workgroups: vec3<u32>,
    @builtin(local_invocation_index) local_index: u32,
) {
    let i = linear_index(workgroup, num_workgroups, local_index, WORKGROUP_SIZE);
    if i >= dims.width * dims.height {
        return;
    }
    grey[i] = luma(unpack4x8unorm(rgba[i]).rgb);
}
