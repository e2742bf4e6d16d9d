// L_rgb, second pass, one invocation per pixel: dL/d render = w_rgb ((1 - dssim) sign(x - y)
// - dssim sum_q w(p - q) (a(q) + b(q) x(p) + c(q) y(p))) / (3 W H), added to the rgb
// channels of the upstream gradient. CPU twin: splat::losses::reference::rgb_loss.
#include "common/loss.wgsl"
#include "common/ssim.wgsl"

const OUT_STRIDE: u32 = 12u;

@group(0) @binding(2) var<storage, read> image: array<f32>;
@group(0) @binding(3) var<storage, read> target_rgb: array<u32>;
@group(0) @binding(4) var<storage, read> coeff: array<f32>;
@group(0) @binding(5) var<storage, read_write> grad_image: array<f32>;

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= loss.width || gid.y >= loss.height {
        return;
    }
    let x = i32(gid.x);
    let y = i32(gid.y);
    let p = gid.y * loss.width + gid.x;
    let xr = vec3<f32>(image[p * OUT_STRIDE], image[p * OUT_STRIDE + 1u], image[p * OUT_STRIDE + 2u]);
    let yt = unpack_rgb(target_rgb[p]);
    var g = vec3<f32>(0.0);
    for (var dy = -SSIM_RADIUS; dy <= SSIM_RADIUS; dy++) {
        for (var dx = -SSIM_RADIUS; dx <= SSIM_RADIUS; dx++) {
            let qx = x + dx;
            let qy = y + dy;
            if qx < 0 || qy < 0 || qx >= i32(loss.width) || qy >= i32(loss.height) {
                continue;
            }
            let w = SSIM_G[dy + SSIM_RADIUS] * SSIM_G[dx + SSIM_RADIUS];
            let q = 9u * (u32(qy) * loss.width + u32(qx));
            let a = vec3<f32>(coeff[q], coeff[q + 3u], coeff[q + 6u]);
            let b = vec3<f32>(coeff[q + 1u], coeff[q + 4u], coeff[q + 7u]);
            let c = vec3<f32>(coeff[q + 2u], coeff[q + 5u], coeff[q + 8u]);
            g += w * (a + b * xr + c * yt);
        }
    }
    let inv = 1.0 / f32(3u * loss.width * loss.height);
    let grad = loss.w_rgb * ((1.0 - loss.dssim) * sign(xr - yt) - loss.dssim * g) * inv;
    grad_image[p * OUT_STRIDE] += grad.x;
    grad_image[p * OUT_STRIDE + 1u] += grad.y;
    grad_image[p * OUT_STRIDE + 2u] += grad.z;
}
