// L_dn, second pass, one invocation per pixel q: its depth is in the stencils of its four
// neighbours, P(q) = D(q) ray(q), so dL/dD(q) = ray(q) . (g_a(q - x) - g_a(q + x) +
// g_b(q - y) - g_b(q + y)), added to the depth channel.
#include "common/loss.wgsl"

const OUT_STRIDE: u32 = 12u;
const DEPTH: u32 = 8u;

@group(0) @binding(2) var<storage, read> stencil_grad: array<f32>;
@group(0) @binding(3) var<storage, read_write> grad_image: array<f32>;

fn g_a(x: i32, y: i32) -> vec3<f32> {
    if x < 0 || y < 0 || x >= i32(loss.width) || y >= i32(loss.height) {
        return vec3<f32>(0.0);
    }
    let s = 6u * (u32(y) * loss.width + u32(x));
    return vec3<f32>(stencil_grad[s], stencil_grad[s + 1u], stencil_grad[s + 2u]);
}

fn g_b(x: i32, y: i32) -> vec3<f32> {
    if x < 0 || y < 0 || x >= i32(loss.width) || y >= i32(loss.height) {
        return vec3<f32>(0.0);
    }
    let s = 6u * (u32(y) * loss.width + u32(x)) + 3u;
    return vec3<f32>(stencil_grad[s], stencil_grad[s + 1u], stencil_grad[s + 2u]);
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= loss.width || gid.y >= loss.height {
        return;
    }
    let x = i32(gid.x);
    let y = i32(gid.y);
    // The pixel is "x+1" of its left neighbour's stencil, "x-1" of its right one's, etc.
    let g = g_a(x - 1, y) - g_a(x + 1, y) + g_b(x, y - 1) - g_b(x, y + 1);
    let p = gid.y * loss.width + gid.x;
    grad_image[p * OUT_STRIDE + DEPTH] += dot(loss_ray(x, y), g);
}
