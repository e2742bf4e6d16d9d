// Backward of splat_project.wgsl: chains dL/d(projected record) of each Gaussian to its mean,
// quaternion, log-scales, opacity logit and SH coefficients (same record layout and stride as
// the parameters). Culled Gaussians get zero gradients, so a non-finite splat never poisons
// the others. One thread per Gaussian: no atomics, deterministic.
#include "common/splat.wgsl"
#include "common/splat_records.wgsl"
#include "common/dispatch.wgsl"

@group(0) @binding(3) var<storage, read> grad_projected: array<f32>;
@group(0) @binding(4) var<storage, read> tile_counts: array<u32>;
// The window's gradient records, laid out as `gaussians`.
@group(0) @binding(5) var<storage, read_write> grads: array<f32>;

const WORKGROUP: u32 = 256u;

// dL/dq of R(q / |q|) given G = dL/dR (columns).
fn rotation_backward(qr: vec4<f32>, q_norm: f32, gr: mat3x3<f32>) -> vec4<f32> {
    let q = qr / q_norm;
    let w = q.x;
    let x = q.y;
    let y = q.z;
    let z = q.w;
    // g(i, j) = dL/dR[row i][col j] = gr[j][i].
    let g00 = gr[0][0];
    let g01 = gr[1][0];
    let g02 = gr[2][0];
    let g10 = gr[0][1];
    let g11 = gr[1][1];
    let g12 = gr[2][1];
    let g20 = gr[0][2];
    let g21 = gr[1][2];
    let g22 = gr[2][2];
    let dq = 2.0 * vec4<f32>(
        -z * g01 + y * g02 + z * g10 - x * g12 - y * g20 + x * g21,
        y * g01 + z * g02 + y * g10 - 2.0 * x * g11 - w * g12 + z * g20 + w * g21 - 2.0 * x * g22,
        -2.0 * y * g00 + x * g01 + w * g02 + x * g10 + z * g12 - w * g20 + z * g21 - 2.0 * y * g22,
        -2.0 * z * g00 - w * g01 + x * g02 + w * g10 - 2.0 * z * g11 + y * g12 + x * g20 + y * g21,
    );
    return (dq - q * dot(q, dq)) / q_norm;
}

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    // Local record j of the window, Gaussian i.
    let j = linear_index(wid, nwg, lid, WORKGROUP);
    if j >= window.count {
        return;
    }
    let i = window.first + j;
    let stride = gaussian_stride(params.sh_coeffs);
    let base = j * stride;
    for (var c = 0u; c < stride; c++) {
        grads[base + c] = 0.0;
    }
    if tile_counts[i] == 0u {
        return;
    }
    let g = load_gaussian(j);
    let geo = project_gaussian(g, params);
    if !geo.visible {
        return;
    }
    let gp = i * PROJ_STRIDE;
    let g_mean2d = vec2<f32>(grad_projected[gp], grad_projected[gp + 1u]);
    let g_conic = vec3<f32>(grad_projected[gp + 2u], grad_projected[gp + 3u], grad_projected[gp + 4u]);
    let g_opacity = grad_projected[gp + 5u];
    var g_rgb = vec3<f32>(grad_projected[gp + 6u], grad_projected[gp + 7u], grad_projected[gp + 8u]);
    let g_normal = vec3<f32>(grad_projected[gp + 9u], grad_projected[gp + 10u], grad_projected[gp + 11u]);
    let g_distance = grad_projected[gp + 12u];
    let g_z = grad_projected[gp + 13u];

    // SH colour: rgb = max(sum_k b_k(dir) sh_k + 0.5, 0), dir = (mean - centre) / |...|.
    let dir_raw = g.mean - params.centre.xyz;
    let dir_len = length(dir_raw);
    let dir = dir_raw / dir_len;
    let sh = base + SH_OFFSET;
    var raw = vec3<f32>(0.5);
    for (var k = 0u; k < params.sh_active; k++) {
        raw += sh_basis(dir, k) * vec3<f32>(gaussians[sh + 3u * k], gaussians[sh + 3u * k + 1u], gaussians[sh + 3u * k + 2u]);
    }
    g_rgb = select(g_rgb, vec3<f32>(0.0), raw < vec3<f32>(0.0));
    var g_dir = vec3<f32>(0.0);
    for (var k = 0u; k < params.sh_active; k++) {
        let bk = sh_basis(dir, k);
        let c = vec3<f32>(gaussians[sh + 3u * k], gaussians[sh + 3u * k + 1u], gaussians[sh + 3u * k + 2u]);
        grads[sh + 3u * k] = bk * g_rgb.x;
        grads[sh + 3u * k + 1u] = bk * g_rgb.y;
        grads[sh + 3u * k + 2u] = bk * g_rgb.z;
        g_dir += sh_basis_grad(dir, k) * dot(c, g_rgb);
    }
    var g_mean = (g_dir - dir * dot(dir, g_dir)) / dir_len;

    grads[base + 10u] = g_opacity * geo.opacity * (1.0 - geo.opacity);

    let w = world_to_camera(params);
    let mc = geo.mean_cam;
    let fx = params.k.x;
    let fy = params.k.y;
    let z = mc.z;
    var g_rot = mat3x3<f32>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));

    // Normal n = flip * W R[:, axis], distance = -n.mc, depth feature = mc.z.
    var g_mc = -g_distance * geo.normal + vec3<f32>(0.0, 0.0, g_z);
    let g_n = g_normal - g_distance * mc;
    g_rot[geo.axis] = transpose(w) * (geo.flip * g_n);

    // mean2d = (fx x / z + cx, fy y / z + cy).
    g_mc += vec3<f32>(
        g_mean2d.x * fx / z,
        g_mean2d.y * fy / z,
        -(g_mean2d.x * fx * mc.x + g_mean2d.y * fy * mc.y) / (z * z),
    );

    // Conic Q = cov2d^-1: dL/dcov2d = -Q G_Q Q, G_Q symmetric with the off-diagonal halved.
    let q = mat2x2<f32>(vec2<f32>(geo.conic.x, geo.conic.y), vec2<f32>(geo.conic.y, geo.conic.z));
    let gq = mat2x2<f32>(vec2<f32>(g_conic.x, 0.5 * g_conic.y), vec2<f32>(0.5 * g_conic.y, g_conic.z));
    let g_cov = -1.0 * (q * gq * q);
    // cov2d = T Sigma T^T with T = J W.
    let g_t = 2.0 * (g_cov * geo.jt * geo.sigma);
    let g_sigma = transpose(geo.jt) * g_cov * geo.jt;
    let g_j = g_t * transpose(w);
    let tc = geo.t_clamped;
    g_mc.z += (-g_j[0][0] * fx - g_j[1][1] * fy + g_j[2][0] * fx * tc.x + g_j[2][1] * fy * tc.y) / (z * z);
    let g_tc = vec2<f32>(-g_j[2][0] * fx / z, -g_j[2][1] * fy / z);
    if geo.t_ratio.x == tc.x {
        g_mc.x += g_tc.x / z;
        g_mc.z -= g_tc.x * mc.x / (z * z);
    }
    if geo.t_ratio.y == tc.y {
        g_mc.y += g_tc.y / z;
        g_mc.z -= g_tc.y * mc.y / (z * z);
    }

    // Sigma = M M^T with M = R diag(s).
    let s = geo.scale;
    let m = mat3x3<f32>(geo.rot[0] * s.x, geo.rot[1] * s.y, geo.rot[2] * s.z);
    let g_m = 2.0 * (g_sigma * m);
    g_rot[0] += g_m[0] * s.x;
    g_rot[1] += g_m[1] * s.y;
    g_rot[2] += g_m[2] * s.z;
    let g_log_scale = vec3<f32>(dot(g_m[0], geo.rot[0]), dot(g_m[1], geo.rot[1]), dot(g_m[2], geo.rot[2])) * s;

    let g_q = rotation_backward(g.rotation, geo.q_norm, g_rot);
    g_mean += transpose(w) * g_mc;

    grads[base] = g_mean.x;
    grads[base + 1u] = g_mean.y;
    grads[base + 2u] = g_mean.z;
    grads[base + 3u] = g_q.x;
    grads[base + 4u] = g_q.y;
    grads[base + 5u] = g_q.z;
    grads[base + 6u] = g_q.w;
    grads[base + 7u] = g_log_scale.x;
    grads[base + 8u] = g_log_scale.y;
    grads[base + 9u] = g_log_scale.z;
}
