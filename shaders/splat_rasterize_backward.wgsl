// Backward of splat_rasterize.wgsl for one tile (TILE x TILE pixels, one workgroup): walks each pixel's list back to front,
// restoring the transmittance T_i = T_(i+1) / (1 - alpha_i), and accumulates dL/d(projected
// record) of every contributing Gaussian (mean2d, conic, opacity, rgb, normal, distance, depth).
//
// For a blended channel C = sum_i f_i alpha_i T_i + T_final bg, with B_i the value "behind" i,
// B_(i-1) = alpha_i f_i + (1 - alpha_i) B_i and B_last = bg:
//   dC/df_i = alpha_i T_i,   dC/dalpha_i = T_i (f_i - B_i).
// Alpha is the channel with f = 1, bg = 0. The unbiased depth z = D / (-N.r) is folded into the
// N and D gradients first: dz/dD = 1 / (-N.r), dz/dN = D r / (N.r)^2.
#include "common/splat.wgsl"
#include "common/splat_grad_cas.wgsl"

@group(0) @binding(0) var<uniform> params: SplatParams;
@group(0) @binding(1) var<storage, read> ranges: array<u32>;
@group(0) @binding(2) var<storage, read> tile_values: array<u32>;
@group(0) @binding(3) var<storage, read> projected: array<f32>;
@group(0) @binding(4) var<storage, read> image: array<f32>;
@group(0) @binding(5) var<storage, read> last_entry: array<u32>;
@group(0) @binding(6) var<storage, read> grad_image: array<f32>;

@compute @workgroup_size(16, 16)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let px = wid.xy * TILE + lid.xy;
    if px.x >= params.width || px.y >= params.height {
        return;
    }
    let tile = wid.y * params.tiles_x + wid.x;
    let start = ranges[2u * tile];
    let p = px.y * params.width + px.x;
    let b = p * OUT_STRIDE;
    let planar = (params.flags & FLAG_PLANAR) != 0u;
    let centre = vec2<f32>(px) + 0.5;

    let g_rgb = vec3<f32>(grad_image[b], grad_image[b + 1u], grad_image[b + 2u]);
    let g_alpha = grad_image[b + 3u];
    var g_normal = vec3<f32>(0.0);
    var g_distance = 0.0;
    var g_expected = 0.0;
    if planar {
        g_normal = vec3<f32>(grad_image[b + 4u], grad_image[b + 5u], grad_image[b + 6u]);
        g_distance = grad_image[b + 7u];
        g_expected = grad_image[b + 9u];
        let normal = vec3<f32>(image[b + 4u], image[b + 5u], image[b + 6u]);
        let r = pixel_ray(px.x, px.y, params);
        let den = -dot(normal, r);
        let g_depth = grad_image[b + 8u];
        if den > DEPTH_MIN_DENOMINATOR && g_depth != 0.0 {
            g_distance += g_depth / den;
            g_normal += g_depth * image[b + 7u] / (den * den) * r;
        }
    }

    var t = image[b + 11u];
    var behind_rgb = params.background.xyz;
    var behind_alpha = 0.0;
    var behind_normal = vec3<f32>(0.0);
    var behind_distance = 0.0;
    var behind_z = 0.0;
    let count = last_entry[p];
    for (var e = count; e > 0u; e--) {
        let g = tile_values[start + e - 1u];
        let o = g * PROJ_STRIDE;
        let d = centre - vec2<f32>(projected[o], projected[o + 1u]);
        let conic = vec3<f32>(projected[o + 2u], projected[o + 3u], projected[o + 4u]);
        let opacity = projected[o + 5u];
        let weight = gaussian_weight(conic, d);
        let og = opacity * weight;
        let cut = cut_alpha(og, params);
        let alpha = cut.x;
        if alpha <= 0.0 {
            continue;
        }
        t = t / (1.0 - alpha);
        let w = alpha * t;
        let rgb = vec3<f32>(projected[o + 6u], projected[o + 7u], projected[o + 8u]);
        var g_a = dot(g_rgb, rgb - behind_rgb) + g_alpha * (1.0 - behind_alpha);
        behind_rgb = alpha * rgb + (1.0 - alpha) * behind_rgb;
        behind_alpha = alpha + (1.0 - alpha) * behind_alpha;
        grad_add(g * PROJ_STRIDE + 6u, w * g_rgb.x);
        grad_add(g * PROJ_STRIDE + 7u, w * g_rgb.y);
        grad_add(g * PROJ_STRIDE + 8u, w * g_rgb.z);
        if planar {
            let n = vec3<f32>(projected[o + 9u], projected[o + 10u], projected[o + 11u]);
            let dist = projected[o + 12u];
            let z = projected[o + 13u];
            g_a += dot(g_normal, n - behind_normal) + g_distance * (dist - behind_distance)
                + g_expected * (z - behind_z);
            behind_normal = alpha * n + (1.0 - alpha) * behind_normal;
            behind_distance = alpha * dist + (1.0 - alpha) * behind_distance;
            behind_z = alpha * z + (1.0 - alpha) * behind_z;
            grad_add(g * PROJ_STRIDE + 9u, w * g_normal.x);
            grad_add(g * PROJ_STRIDE + 10u, w * g_normal.y);
            grad_add(g * PROJ_STRIDE + 11u, w * g_normal.z);
            grad_add(g * PROJ_STRIDE + 12u, w * g_distance);
            grad_add(g * PROJ_STRIDE + 13u, w * g_expected);
        }
        g_a *= t;
        // alpha = cut(o * exp(power)), power = -(a dx^2 + c dy^2) / 2 - b dx dy, d = pixel - mean.
        let g_og = g_a * cut.y;
        let g_power = g_og * og;
        grad_add(g * PROJ_STRIDE + 5u, g_og * weight);
        grad_add(g * PROJ_STRIDE + 0u, g_power * (conic.x * d.x + conic.y * d.y));
        grad_add(g * PROJ_STRIDE + 1u, g_power * (conic.y * d.x + conic.z * d.y));
        grad_add(g * PROJ_STRIDE + 2u, -0.5 * g_power * d.x * d.x);
        grad_add(g * PROJ_STRIDE + 3u, -g_power * d.x * d.y);
        grad_add(g * PROJ_STRIDE + 4u, -0.5 * g_power * d.y * d.y);
    }
}
