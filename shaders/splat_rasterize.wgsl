// Front-to-back alpha blending of one tile (TILE x TILE pixels, one workgroup; the rasterizer
// sets the size per device, 16 on a GPU): colour, alpha, and (planar path) normal N,
// plane distance D, unbiased depth D / (-N.r) with r through the pixel centre and the real
// principal point, expected depth and median depth. Records, per pixel, how many entries of the
// tile's list were walked (the backward pass starts there) and the final transmittance.
#include "common/splat.wgsl"

@group(0) @binding(0) var<uniform> params: SplatParams;
@group(0) @binding(1) var<storage, read> ranges: array<u32>;
@group(0) @binding(2) var<storage, read> tile_values: array<u32>;
@group(0) @binding(3) var<storage, read> projected: array<f32>;
@group(0) @binding(4) var<storage, read_write> image: array<f32>;
@group(0) @binding(5) var<storage, read_write> last_entry: array<u32>;

@compute @workgroup_size(16, 16)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let px = wid.xy * TILE + lid.xy;
    if px.x >= params.width || px.y >= params.height {
        return;
    }
    let tile = wid.y * params.tiles_x + wid.x;
    let start = ranges[2u * tile];
    let end = ranges[2u * tile + 1u];
    let centre = vec2<f32>(px) + 0.5;
    let planar = (params.flags & FLAG_PLANAR) != 0u;
    let smooth_cut = (params.flags & FLAG_SMOOTH) != 0u;

    var t = 1.0;
    var rgb = vec3<f32>(0.0);
    var normal = vec3<f32>(0.0);
    var distance = 0.0;
    var expected = 0.0;
    var median = 0.0;
    var median_found = false;
    var last = 0u;
    for (var j = start; j < end; j++) {
        let o = tile_values[j] * PROJ_STRIDE;
        let d = centre - vec2<f32>(projected[o], projected[o + 1u]);
        let conic = vec3<f32>(projected[o + 2u], projected[o + 3u], projected[o + 4u]);
        let alpha = cut_alpha(projected[o + 5u] * gaussian_weight(conic, d), params).x;
        if alpha <= 0.0 {
            continue;
        }
        let next = t * (1.0 - alpha);
        if !smooth_cut && next < params.min_transmittance {
            break;
        }
        let w = alpha * t;
        rgb += w * vec3<f32>(projected[o + 6u], projected[o + 7u], projected[o + 8u]);
        if planar {
            normal += w * vec3<f32>(projected[o + 9u], projected[o + 10u], projected[o + 11u]);
            distance += w * projected[o + 12u];
            let z = projected[o + 13u];
            expected += w * z;
            if !median_found && next < 0.5 {
                median = z;
                median_found = true;
            }
        }
        t = next;
        last = j - start + 1u;
    }

    let p = px.y * params.width + px.x;
    let b = p * OUT_STRIDE;
    rgb += t * params.background.xyz;
    image[b] = rgb.x;
    image[b + 1u] = rgb.y;
    image[b + 2u] = rgb.z;
    image[b + 3u] = 1.0 - t;
    var depth = 0.0;
    let den = -dot(normal, pixel_ray(px.x, px.y, params));
    if den > DEPTH_MIN_DENOMINATOR {
        depth = distance / den;
    }
    image[b + 4u] = normal.x;
    image[b + 5u] = normal.y;
    image[b + 6u] = normal.z;
    image[b + 7u] = distance;
    image[b + 8u] = depth;
    image[b + 9u] = expected;
    image[b + 10u] = median;
    image[b + 11u] = t;
    last_entry[p] = last;
}
