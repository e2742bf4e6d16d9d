// L_gc, one invocation per reference pixel: for sampled pixels with rendered depth, the
// forward-backward reprojection error through the reference depth and the source's rendered
// depth (held fixed): X = d ray(p) -> source pixel p_s -> d_s(p_s) (bilinear, all taps > 0) ->
// back to the reference pixel p'; e = |p' - p|. Adds w_geometric d min(e, cap) / samples / dd
// into the depth channel, writes e (or -1) for the photometric term's mask, and the value.
// CPU twin: splat::losses::reference::multiview_geometric.
#include "common/multiview.wgsl"

@group(0) @binding(2) var<storage, read> image: array<f32>;
@group(0) @binding(3) var<storage, read> src_image: array<f32>;
@group(0) @binding(4) var<storage, read_write> mv_error: array<f32>;
@group(0) @binding(5) var<storage, read_write> grad_image: array<f32>;

fn src_depth(i: u32, j: u32) -> f32 {
    return src_image[(j * mv.src_width + i) * MV_OUT_STRIDE + MV_DEPTH];
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    var l = 0.0;
    if gid.x < mv.width && gid.y < mv.height {
        let p = gid.y * mv.width + gid.x;
        var e_out = -1.0;
        let d = image[p * MV_OUT_STRIDE + MV_DEPTH];
        if mv_sampled(p) && d > 0.0 {
            let m = mv_ref_ray(gid.x, gid.y);
            let rm = mv_rotate(m);
            let xs = d * rm + mv_t();
            let ks = mv.k_src;
            if xs.z > 1e-9 {
                let ps = vec2<f32>(ks.x * xs.x / xs.z + ks.z, ks.y * xs.y / xs.z + ks.w);
                if mv_samplable(ps.x, ps.y, mv.src_width, mv.src_height) {
                    let f = ps - 0.5;
                    let i0 = u32(floor(f.x));
                    let j0 = u32(floor(f.y));
                    let fr = f - floor(f);
                    let p00 = src_depth(i0, j0);
                    let p10 = src_depth(i0 + 1u, j0);
                    let p01 = src_depth(i0, j0 + 1u);
                    let p11 = src_depth(i0 + 1u, j0 + 1u);
                    if p00 > 0.0 && p10 > 0.0 && p01 > 0.0 && p11 > 0.0 {
                        let top = p00 + (p10 - p00) * fr.x;
                        let bottom = p01 + (p11 - p01) * fr.x;
                        let ds = top + (bottom - top) * fr.y;
                        let g_ds = vec2<f32>((p10 - p00) * (1.0 - fr.y) + (p11 - p01) * fr.y, bottom - top);
                        let q = vec3<f32>((ps.x - ks.z) / ks.x, (ps.y - ks.w) / ks.y, 1.0);
                        let ysrc = ds * q - mv_t();
                        let yr = mv_rotate_back(ysrc);
                        let kr = mv.k_ref;
                        if yr.z > 1e-9 {
                            let pb = vec2<f32>(kr.x * yr.x / yr.z + kr.z, kr.y * yr.y / yr.z + kr.w);
                            let diff = pb - (vec2<f32>(gid.xy) + 0.5);
                            let e = length(diff);
                            e_out = e;
                            l = min(e, mv.cap) * mv.inv_samples;
                            if e < mv.cap && e > 1e-12 {
                                let g_pb = diff / e * mv.inv_samples;
                                let g_yr = vec3<f32>(
                                    g_pb.x * kr.x / yr.z,
                                    g_pb.y * kr.y / yr.z,
                                    -(g_pb.x * kr.x * yr.x + g_pb.y * kr.y * yr.y) / (yr.z * yr.z),
                                );
                                let g_ysrc = mv_rotate(g_yr);
                                let g_ds_total = dot(g_ysrc, q);
                                let g_ps = vec2<f32>(
                                    g_ds_total * g_ds.x + ds * g_ysrc.x / ks.x,
                                    g_ds_total * g_ds.y + ds * g_ysrc.y / ks.y,
                                );
                                let g_xs = vec3<f32>(
                                    g_ps.x * ks.x / xs.z,
                                    g_ps.y * ks.y / xs.z,
                                    -(g_ps.x * ks.x * xs.x + g_ps.y * ks.y * xs.y) / (xs.z * xs.z),
                                );
                                grad_image[p * MV_OUT_STRIDE + MV_DEPTH] += mv.w_geometric * dot(g_xs, rm);
                            }
                        }
                    }
                }
            }
        }
        mv_error[p] = e_out;
    }
    loss_reduce_add(SLOT_MULTIVIEW_GEOMETRIC, lid, l);
}
