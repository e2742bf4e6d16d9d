// L_rgb, pass 2 of 4, one invocation per pixel: the vertical sums of pass 1 complete the
// 11x11 window (zero padding at the edges); from the moments, the SSIM per colour channel,
// the coefficients (a, b, c) of its gradient, dS(q)/dx(p) = w(p - q) (a(q) + b(q) x(p) +
// c(q) y(p)), and the loss values (L1, 1 - SSIM, squared error) summed into the scalars.
// CPU twin: splat::losses::reference::rgb_loss.
#include "common/loss.wgsl"
#include "common/loss_rgb.wgsl"
#include "common/ssim.wgsl"

@group(0) @binding(5) var<storage, read> rows: array<f32>;
// 9 floats per pixel: (a, b, c) of red, green, blue.
@group(0) @binding(6) var<storage, read_write> coeff: array<f32>;

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    var l1 = 0.0;
    var dssim_sum = 0.0;
    var sq = 0.0;
    if gid.x < loss.width && gid.y < loss.height {
        var s: array<vec3<f32>, 5>;
        for (var k = 0u; k < 5u; k++) {
            s[k] = vec3<f32>(0.0);
        }
        for (var d = -SSIM_RADIUS; d <= SSIM_RADIUS; d++) {
            let y = i32(gid.y) + d;
            if !in_image(i32(gid.x), y) {
                continue;
            }
            let o = 15u * (u32(y) * loss.width + gid.x);
            let w = SSIM_G[d + SSIM_RADIUS];
            for (var k = 0u; k < 5u; k++) {
                s[k] += w * vec3<f32>(rows[o + 3u * k], rows[o + 3u * k + 1u], rows[o + 3u * k + 2u]);
            }
        }
        let mx = s[0];
        let my = s[1];
        let vx = s[2] - mx * mx;
        let vy = s[3] - my * my;
        let cxy = s[4] - mx * my;
        let a1 = 2.0 * mx * my + SSIM_C1;
        let a2 = 2.0 * cxy + SSIM_C2;
        let b1 = mx * mx + my * my + SSIM_C1;
        let b2 = vx + vy + SSIM_C2;
        let ssim = a1 * a2 / (b1 * b2);
        let d_mx = 2.0 * my * a2 / (b1 * b2) - ssim * 2.0 * mx / b1;
        let d_vx = -ssim / b2;
        let d_cxy = 2.0 * a1 / (b1 * b2);
        let ca = d_mx - 2.0 * d_vx * mx - d_cxy * my;
        let cb = 2.0 * d_vx;
        let p = gid.y * loss.width + gid.x;
        for (var c = 0u; c < 3u; c++) {
            coeff[9u * p + 3u * c] = ca[c];
            coeff[9u * p + 3u * c + 1u] = cb[c];
            coeff[9u * p + 3u * c + 2u] = d_cxy[c];
        }
        let d = abs(composite_at(p) - target_at(p));
        l1 = d.x + d.y + d.z;
        sq = dot(d, d);
        dssim_sum = 3.0 - (ssim.x + ssim.y + ssim.z);
    }
    let inv = 1.0 / f32(3u * loss.width * loss.height);
    loss_reduce_add(SLOT_L1, lid, l1 * inv);
    loss_reduce_add(SLOT_SSIM, lid, dssim_sum * inv);
    loss_reduce_add(SLOT_MSE, lid, sq * inv);
}
