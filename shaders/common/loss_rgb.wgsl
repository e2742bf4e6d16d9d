// L_rgb's inputs, shared by its four passes: the render (rendered over black), the target
// RGBA8 words and the trained background colour. The colour the loss sees is the render
// composited over that background, C = c + (1 - alpha) bg (CPU twin:
// splat::losses::reference::composite).
#include "common/loss.wgsl"

const OUT_STRIDE: u32 = 12u;
const ALPHA: u32 = 3u;

@group(0) @binding(2) var<storage, read> image: array<f32>;
@group(0) @binding(3) var<storage, read> target_rgb: array<u32>;
@group(0) @binding(4) var<storage, read> background: array<f32>;

fn in_image(x: i32, y: i32) -> bool {
    return x >= 0 && y >= 0 && x < i32(loss.width) && y < i32(loss.height);
}

fn composite_at(p: u32) -> vec3<f32> {
    let b = p * OUT_STRIDE;
    let bg = vec3<f32>(background[0], background[1], background[2]);
    return vec3<f32>(image[b], image[b + 1u], image[b + 2u]) + (1.0 - image[b + ALPHA]) * bg;
}

fn target_at(p: u32) -> vec3<f32> {
    return unpack_rgb(target_rgb[p]);
}
