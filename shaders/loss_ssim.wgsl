// L_rgb, first pass, one invocation per pixel: the SSIM of render against target over the
// 11x11 window (zero padding at the edges) per colour channel, the coefficients (a, b, c)
// of its gradient, dS(q)/dx(p) = w(p - q) (a(q) + b(q) x(p) + c(q) y(p)), and the loss value
// (1 - dssim) |x - y| + dssim (1 - S) summed into the scalars. loss_rgb_grad.wgsl gathers
// the coefficients into the gradient. CPU twin: splat::losses::reference::rgb_loss.
#include "common/loss.wgsl"
#include "common/ssim.wgsl"

const OUT_STRIDE: u32 = 12u;

@group(0) @binding(2) var<storage, read> image: array<f32>;
@group(0) @binding(3) var<storage, read> target_rgb: array<u32>;
// 9 floats per pixel: (a, b, c) of red, green, blue.
@group(0) @binding(4) var<storage, read_write> coeff: array<f32>;

fn render_at(x: i32, y: i32, c: u32) -> f32 {
    if x < 0 || y < 0 || x >= i32(loss.width) || y >= i32(loss.height) {
        return 0.0;
    }
    return image[(u32(y) * loss.width + u32(x)) * OUT_STRIDE + c];
}

fn target_at(x: i32, y: i32) -> vec3<f32> {
    if x < 0 || y < 0 || x >= i32(loss.width) || y >= i32(loss.height) {
        return vec3<f32>(0.0);
    }
    return unpack_rgb(target_rgb[u32(y) * loss.width + u32(x)]);
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let inside = gid.x < loss.width && gid.y < loss.height;
    var l1 = 0.0;
    var dssim_sum = 0.0;
    if inside {
        let x = i32(gid.x);
        let y = i32(gid.y);
        var mx = vec3<f32>(0.0);
        var my = vec3<f32>(0.0);
        var sxx = vec3<f32>(0.0);
        var syy = vec3<f32>(0.0);
        var sxy = vec3<f32>(0.0);
        for (var dy = -SSIM_RADIUS; dy <= SSIM_RADIUS; dy++) {
            for (var dx = -SSIM_RADIUS; dx <= SSIM_RADIUS; dx++) {
                let w = SSIM_G[dy + SSIM_RADIUS] * SSIM_G[dx + SSIM_RADIUS];
                let a = vec3<f32>(render_at(x + dx, y + dy, 0u), render_at(x + dx, y + dy, 1u), render_at(x + dx, y + dy, 2u));
                let b = target_at(x + dx, y + dy);
                mx += w * a;
                my += w * b;
                sxx += w * a * a;
                syy += w * b * b;
                sxy += w * a * b;
            }
        }
        let vx = sxx - mx * mx;
        let vy = syy - my * my;
        let cxy = sxy - mx * my;
        let a1 = 2.0 * mx * my + SSIM_C1;
        let a2 = 2.0 * cxy + SSIM_C2;
        let b1 = mx * mx + my * my + SSIM_C1;
        let b2 = vx + vy + SSIM_C2;
        let s = a1 * a2 / (b1 * b2);
        let d_mx = 2.0 * my * a2 / (b1 * b2) - s * 2.0 * mx / b1;
        let d_vx = -s / b2;
        let d_cxy = 2.0 * a1 / (b1 * b2);
        let ca = d_mx - 2.0 * d_vx * mx - d_cxy * my;
        let cb = 2.0 * d_vx;
        let p = gid.y * loss.width + gid.x;
        for (var c = 0u; c < 3u; c++) {
            coeff[9u * p + 3u * c] = ca[c];
            coeff[9u * p + 3u * c + 1u] = cb[c];
            coeff[9u * p + 3u * c + 2u] = d_cxy[c];
        }
        let xr = vec3<f32>(render_at(x, y, 0u), render_at(x, y, 1u), render_at(x, y, 2u));
        let d = abs(xr - target_at(x, y));
        l1 = d.x + d.y + d.z;
        dssim_sum = 3.0 - (s.x + s.y + s.z);
    }
    // Unweighted means over pixels and channels: the loss is (1 - dssim) L1 + dssim (1 - SSIM).
    let inv = 1.0 / f32(3u * loss.width * loss.height);
    loss_reduce_add(SLOT_L1, lid, l1 * inv);
    loss_reduce_add(SLOT_SSIM, lid, dssim_sum * inv);
}
