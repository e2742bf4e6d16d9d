// L_rgb, pass 3 of 4, one invocation per pixel: the horizontal 11-tap sums of the SSIM
// gradient coefficients (a, b, c per channel), the first half of gathering them back.
#include "common/loss.wgsl"
#include "common/loss_rgb.wgsl"
#include "common/ssim.wgsl"

@group(0) @binding(6) var<storage, read> coeff: array<f32>;
@group(0) @binding(7) var<storage, read_write> coeff_rows: array<f32>;

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= loss.width || gid.y >= loss.height {
        return;
    }
    var s: array<f32, 9>;
    for (var k = 0u; k < 9u; k++) {
        s[k] = 0.0;
    }
    for (var d = -SSIM_RADIUS; d <= SSIM_RADIUS; d++) {
        let x = i32(gid.x) + d;
        if !in_image(x, i32(gid.y)) {
            continue;
        }
        let q = 9u * (gid.y * loss.width + u32(x));
        let w = SSIM_G[d + SSIM_RADIUS];
        for (var k = 0u; k < 9u; k++) {
            s[k] += w * coeff[q + k];
        }
    }
    let o = 9u * (gid.y * loss.width + gid.x);
    for (var k = 0u; k < 9u; k++) {
        coeff_rows[o + k] = s[k];
    }
}
