// L_pc, one invocation per reference pixel: for sampled pixels whose forward-backward error
// (loss_multiview_geometric.wgsl) is within max_error, 1 - NCC of the (2r+1)^2 grey patch
// around p against the source patch through the homography of p's rendered plane,
// h = A m - c (n . m) / D with A = K_s R, c = K_s t, m = K_r^-1 [q, 1], n the rendered normal
// and D the rendered plane distance (n.X = -D). Adds w_photometric dL/dn and dL/dD into the
// normal and distance channels, and the value. The source image is held fixed.
// CPU twin: splat::losses::reference::multiview_photometric.
#include "common/multiview.wgsl"
#include "common/image.wgsl"

@group(0) @binding(2) var<storage, read> image: array<f32>;
@group(0) @binding(3) var<storage, read> ref_rgb: array<u32>;
@group(0) @binding(4) var<storage, read> src_rgb: array<u32>;
@group(0) @binding(5) var<storage, read> mv_error: array<f32>;
@group(0) @binding(6) var<storage, read_write> grad_image: array<f32>;

fn src_grey(i: u32, j: u32) -> f32 {
    return luma(unpack_rgb(src_rgb[j * mv.src_width + i]));
}

struct Tap {
    ok: bool,
    value: f32,
    // dvalue / d(u, v).
    grad: vec2<f32>,
    h: vec3<f32>,
}

// The source sample of tap ray m under the plane (n, D).
fn sample_tap(m: vec3<f32>, n: vec3<f32>, dd: f32) -> Tap {
    var t: Tap;
    t.ok = false;
    let ks = mv.k_src;
    let rm = mv_rotate(m);
    let am = vec3<f32>(ks.x * rm.x + ks.z * rm.z, ks.y * rm.y + ks.w * rm.z, rm.z);
    let tt = mv_t();
    let c = vec3<f32>(ks.x * tt.x + ks.z * tt.z, ks.y * tt.y + ks.w * tt.z, tt.z);
    let h = am - c * dot(n, m) / dd;
    if h.z <= 1e-9 {
        return t;
    }
    let u = h.x / h.z;
    let v = h.y / h.z;
    if !mv_samplable(u, v, mv.src_width, mv.src_height) {
        return t;
    }
    let f = vec2<f32>(u, v) - 0.5;
    let i0 = u32(floor(f.x));
    let j0 = u32(floor(f.y));
    let fr = f - floor(f);
    let p00 = src_grey(i0, j0);
    let p10 = src_grey(i0 + 1u, j0);
    let p01 = src_grey(i0, j0 + 1u);
    let p11 = src_grey(i0 + 1u, j0 + 1u);
    let top = p00 + (p10 - p00) * fr.x;
    let bottom = p01 + (p11 - p01) * fr.x;
    t.ok = true;
    t.value = top + (bottom - top) * fr.y;
    t.grad = vec2<f32>((p10 - p00) * (1.0 - fr.y) + (p11 - p01) * fr.y, bottom - top);
    t.h = h;
    return t;
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    var l = 0.0;
    let r = i32(mv.radius);
    let x = i32(gid.x);
    let y = i32(gid.y);
    if gid.x < mv.width && gid.y < mv.height {
        let p = gid.y * mv.width + gid.x;
        let e = mv_error[p];
        let inside = x >= r && y >= r && x + r < i32(mv.width) && y + r < i32(mv.height);
        let b = p * MV_OUT_STRIDE;
        let n = vec3<f32>(image[b + MV_NORMAL], image[b + MV_NORMAL + 1u], image[b + MV_NORMAL + 2u]);
        let dd = image[b + MV_DISTANCE];
        if e >= 0.0 && e <= mv.max_error && inside && abs(dd) >= 1e-9 {
            // First pass: the moments of both patches.
            var ok = true;
            var sa = 0.0;
            var ss = 0.0;
            var saa = 0.0;
            var sss = 0.0;
            var sas = 0.0;
            for (var dy = -r; dy <= r; dy++) {
                for (var dx = -r; dx <= r; dx++) {
                    let qx = u32(x + dx);
                    let qy = u32(y + dy);
                    let t = sample_tap(mv_ref_ray(qx, qy), n, dd);
                    if !t.ok {
                        ok = false;
                    }
                    let a = luma(unpack_rgb(ref_rgb[qy * mv.width + qx]));
                    sa += a;
                    ss += t.value;
                    saa += a * a;
                    sss += t.value * t.value;
                    sas += a * t.value;
                }
            }
            let taps = f32((2 * r + 1) * (2 * r + 1));
            let ma = sa / taps;
            let ms = ss / taps;
            let va = saa / taps - ma * ma;
            let vs = sss / taps - ms * ms;
            let cov = sas / taps - ma * ms;
            if ok && va >= 1e-6 && vs >= 1e-6 {
                let ncc = cov / sqrt(va * vs);
                l = (1.0 - ncc) * mv.inv_samples;
                // Second pass: dL/ds_k through each tap's homography into (n, D).
                let norm = taps * sqrt(va * vs);
                let ks = mv.k_src;
                let tt = mv_t();
                let c = vec3<f32>(ks.x * tt.x + ks.z * tt.z, ks.y * tt.y + ks.w * tt.z, tt.z);
                var g_n = vec3<f32>(0.0);
                var g_d = 0.0;
                for (var dy = -r; dy <= r; dy++) {
                    for (var dx = -r; dx <= r; dx++) {
                        let qx = u32(x + dx);
                        let qy = u32(y + dy);
                        let m = mv_ref_ray(qx, qy);
                        let t = sample_tap(m, n, dd);
                        let a = luma(unpack_rgb(ref_rgb[qy * mv.width + qx]));
                        let g_s = -((a - ma) - cov * (t.value - ms) / vs) / norm * mv.inv_samples;
                        let g_h = vec3<f32>(
                            g_s * t.grad.x / t.h.z,
                            g_s * t.grad.y / t.h.z,
                            -g_s * (t.grad.x * t.h.x + t.grad.y * t.h.y) / (t.h.z * t.h.z),
                        );
                        let gc = dot(g_h, c);
                        g_n -= gc * m / dd;
                        g_d += gc * dot(n, m) / (dd * dd);
                    }
                }
                grad_image[b + MV_NORMAL] += mv.w_photometric * g_n.x;
                grad_image[b + MV_NORMAL + 1u] += mv.w_photometric * g_n.y;
                grad_image[b + MV_NORMAL + 2u] += mv.w_photometric * g_n.z;
                grad_image[b + MV_DISTANCE] += mv.w_photometric * g_d;
            }
        }
    }
    loss_reduce_add(SLOT_MULTIVIEW_PHOTOMETRIC, lid, l);
}
