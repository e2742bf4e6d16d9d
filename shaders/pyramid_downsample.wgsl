// One pyramid level: halve a grey image with the separable [1 3 3 1]/8 filter.
// Output pixel (x, y) is centred on source continuous coordinate (2x + 1, 2y + 1), so the
// intrinsics scale by exactly 1/2 (fx/2, cx/2); the source is read clamp-to-edge.
// Output size is max(1, floor(src / 2)). CPU twin: mvs::pyramid::cpu::downsample.
#include "common/image.wgsl"

@group(0) @binding(0) var<uniform> dims: ImageDims;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

fn tap(k: i32) -> f32 {
    return select(0.375, 0.125, k == 0 || k == 3);
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= dims.width || id.y >= dims.height {
        return;
    }
    let x0 = 2 * i32(id.x) - 1;
    let y0 = 2 * i32(id.y) - 1;
    var acc = 0.0;
    for (var j = 0; j < 4; j++) {
        var row = 0.0;
        for (var i = 0; i < 4; i++) {
            row += tap(i) * src[clamped_index(x0 + i, y0 + j, dims.src_width, dims.src_height)];
        }
        acc += tap(j) * row;
    }
    dst[id.y * dims.width + id.x] = acc;
}
