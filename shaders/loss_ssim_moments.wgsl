// L_rgb, pass 1 of 4, one invocation per pixel: the horizontal 11-tap sums (zero padding) of
// x, y, x^2, y^2, x y per colour channel (x the composited render, y the target), the first
// half of the separable SSIM window. 15 floats per pixel.
#include "common/loss.wgsl"
#include "common/loss_rgb.wgsl"
#include "common/ssim.wgsl"

@group(0) @binding(5) var<storage, read_write> rows: array<f32>;

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= loss.width || gid.y >= loss.height {
        return;
    }
    var s: array<vec3<f32>, 5>;
    for (var k = 0u; k < 5u; k++) {
        s[k] = vec3<f32>(0.0);
    }
    for (var d = -SSIM_RADIUS; d <= SSIM_RADIUS; d++) {
        let x = i32(gid.x) + d;
        if !in_image(x, i32(gid.y)) {
            continue;
        }
        let q = gid.y * loss.width + u32(x);
        let w = SSIM_G[d + SSIM_RADIUS];
        let a = composite_at(q);
        let b = target_at(q);
        s[0] += w * a;
        s[1] += w * b;
        s[2] += w * a * a;
        s[3] += w * b * b;
        s[4] += w * a * b;
    }
    let o = 15u * (gid.y * loss.width + gid.x);
    for (var k = 0u; k < 5u; k++) {
        rows[o + 3u * k] = s[k].x;
        rows[o + 3u * k + 1u] = s[k].y;
        rows[o + 3u * k + 2u] = s[k].z;
    }
}
