// L_rgb, pass 4 of 4, one invocation per pixel: the vertical sums of pass 3 give
// g = sum_q w(p - q) (a(q) + b(q) x(p) + c(q) y(p)), and
// dL/dC = w_rgb ((1 - dssim) sign(x - y) - dssim g) / (3 W H) for the composited colour C.
// Through C = c + (1 - alpha) bg: dL/dc = dL/dC (the rgb channels), dL/dalpha = -dL/dC . bg
// (the alpha channel), and dL/dbg = (1 - alpha) dL/dC, summed over the image into
// background_grad. CPU twin: splat::losses::reference::rgb_loss and composite.
#include "common/loss.wgsl"
#include "common/loss_rgb.wgsl"
#include "common/ssim.wgsl"

@group(0) @binding(7) var<storage, read> coeff_rows: array<f32>;
@group(0) @binding(8) var<storage, read_write> grad_image: array<f32>;
@group(0) @binding(9) var<storage, read_write> background_grad: array<atomic<u32>>;

var<workgroup> bg_partial: array<vec3<f32>, 256>;

fn float_add(i: u32, v: f32) {
    var old = atomicLoad(&background_grad[i]);
    loop {
        let r = atomicCompareExchangeWeak(&background_grad[i], old, bitcast<u32>(bitcast<f32>(old) + v));
        if r.exchanged {
            break;
        }
        old = r.old_value;
    }
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    var g_bg = vec3<f32>(0.0);
    if gid.x < loss.width && gid.y < loss.height {
        var s: array<f32, 9>;
        for (var k = 0u; k < 9u; k++) {
            s[k] = 0.0;
        }
        for (var d = -SSIM_RADIUS; d <= SSIM_RADIUS; d++) {
            let y = i32(gid.y) + d;
            if !in_image(i32(gid.x), y) {
                continue;
            }
            let q = 9u * (u32(y) * loss.width + gid.x);
            let w = SSIM_G[d + SSIM_RADIUS];
            for (var k = 0u; k < 9u; k++) {
                s[k] += w * coeff_rows[q + k];
            }
        }
        let p = gid.y * loss.width + gid.x;
        let xr = composite_at(p);
        let yt = target_at(p);
        let g = vec3<f32>(s[0], s[3], s[6]) + vec3<f32>(s[1], s[4], s[7]) * xr
            + vec3<f32>(s[2], s[5], s[8]) * yt;
        let inv = 1.0 / f32(3u * loss.width * loss.height);
        let g_c = loss.w_rgb * ((1.0 - loss.dssim) * sign(xr - yt) - loss.dssim * g) * inv;
        let b = p * OUT_STRIDE;
        grad_image[b] += g_c.x;
        grad_image[b + 1u] += g_c.y;
        grad_image[b + 2u] += g_c.z;
        let bg = vec3<f32>(background[0], background[1], background[2]);
        grad_image[b + ALPHA] -= dot(g_c, bg);
        g_bg = (1.0 - image[b + ALPHA]) * g_c;
    }
    bg_partial[lid] = g_bg;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s >>= 1u) {
        if lid < s {
            bg_partial[lid] += bg_partial[lid + s];
        }
        workgroupBarrier();
    }
    if lid == 0u {
        float_add(0u, bg_partial[0].x);
        float_add(1u, bg_partial[0].y);
        float_add(2u, bg_partial[0].z);
    }
}
