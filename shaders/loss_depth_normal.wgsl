// L_dn, first pass, one invocation per interior pixel: the normal of the rendered depth map,
// N_d = normalize((P(y+1) - P(y-1)) x (P(x+1) - P(x-1))) with P = D ray, against the
// rendered normal N: weight |N - N_d|_1 over the interior pixels. Adds dL/dN to the normal
// channels and leaves dL/da, dL/db (a, b the two differences) for loss_depth_normal_grad.wgsl,
// which gathers them into the depth channel. A pixel counts when it and its 4 neighbours
// have depth. CPU twin: splat::losses::reference::depth_normal_loss.
#include "common/loss.wgsl"

const OUT_STRIDE: u32 = 12u;
const NORMAL: u32 = 4u;
const DEPTH: u32 = 8u;

@group(0) @binding(2) var<storage, read> image: array<f32>;
@group(0) @binding(3) var<storage, read> edge_weight: array<f32>;
// 6 floats per pixel: dL/da, dL/db (zero where the pixel does not count).
@group(0) @binding(4) var<storage, read_write> stencil_grad: array<f32>;
@group(0) @binding(5) var<storage, read_write> grad_image: array<f32>;

fn depth_at(x: i32, y: i32) -> f32 {
    return image[(u32(y) * loss.width + u32(x)) * OUT_STRIDE + DEPTH];
}

fn point_at(x: i32, y: i32) -> vec3<f32> {
    return depth_at(x, y) * loss_ray(x, y);
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    var l = 0.0;
    let w = i32(loss.width);
    let h = i32(loss.height);
    let x = i32(gid.x);
    let y = i32(gid.y);
    if x < w && y < h {
        let p = u32(y) * loss.width + u32(x);
        var g_a = vec3<f32>(0.0);
        var g_b = vec3<f32>(0.0);
        let interior = x > 0 && y > 0 && x < w - 1 && y < h - 1;
        if interior && depth_at(x, y) > 0.0 && depth_at(x + 1, y) > 0.0 && depth_at(x - 1, y) > 0.0
            && depth_at(x, y + 1) > 0.0 && depth_at(x, y - 1) > 0.0 {
            let a = point_at(x + 1, y) - point_at(x - 1, y);
            let b = point_at(x, y + 1) - point_at(x, y - 1);
            let c = cross(b, a);
            let len = length(c);
            if len > 1e-20 {
                let nd = c / len;
                let n = vec3<f32>(image[p * OUT_STRIDE + NORMAL], image[p * OUT_STRIDE + NORMAL + 1u], image[p * OUT_STRIDE + NORMAL + 2u]);
                let inv = 1.0 / f32((loss.width - 2u) * (loss.height - 2u));
                let wt = edge_weight[p];
                let d = n - nd;
                l = wt * (abs(d.x) + abs(d.y) + abs(d.z)) * inv;
                let g_n = loss.w_depth_normal * wt * sign(d) * inv;
                grad_image[p * OUT_STRIDE + NORMAL] += g_n.x;
                grad_image[p * OUT_STRIDE + NORMAL + 1u] += g_n.y;
                grad_image[p * OUT_STRIDE + NORMAL + 2u] += g_n.z;
                let g_nd = -g_n;
                let g_c = (g_nd - nd * dot(nd, g_nd)) / len;
                g_a = cross(g_c, b);
                g_b = cross(a, g_c);
            }
        }
        stencil_grad[6u * p] = g_a.x;
        stencil_grad[6u * p + 1u] = g_a.y;
        stencil_grad[6u * p + 2u] = g_a.z;
        stencil_grad[6u * p + 3u] = g_b.x;
        stencil_grad[6u * p + 4u] = g_b.y;
        stencil_grad[6u * p + 5u] = g_b.z;
    }
    loss_reduce_add(SLOT_DEPTH_NORMAL, lid, l);
}
