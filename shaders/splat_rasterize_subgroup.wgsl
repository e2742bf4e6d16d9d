// splat_rasterize.wgsl for adapters with subgroups, written for CPU drivers (lavapipe), where
// a storage load costs one pass over the active lanes and every assignment under a divergent
// branch a masked store: lane 0 of each subgroup loads an entry's record (four vec4 loads)
// and broadcasts it, and the walk has no per-pixel branches. A pixel that has terminated (or
// that an entry misses) blends alpha 0, which leaves its sums and transmittance unchanged,
// and the subgroup leaves the list when all its pixels have terminated. The same outputs as
// splat_rasterize.wgsl (test: subgroup_forward_matches_per_pixel_forward). One 1-D workgroup
// of TILE x TILE pixels per tile (WGSL has no subgroup lane id in a 2-D workgroup).
#include "common/splat.wgsl"

@group(0) @binding(0) var<uniform> params: SplatParams;
@group(0) @binding(1) var<storage, read> ranges: array<u32>;
@group(0) @binding(2) var<storage, read> tile_values: array<u32>;
@group(0) @binding(3) var<storage, read> projected: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> image: array<f32>;
@group(0) @binding(5) var<storage, read_write> last_entry: array<u32>;

@compute @workgroup_size(TILE * TILE)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_index) index: u32,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    let px = wid.xy * TILE + vec2<u32>(index % TILE, index / TILE);
    let inside = px.x < params.width && px.y < params.height;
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
    var done = !inside;
    for (var j = start; j < end; j++) {
        if subgroupAll(done) {
            break;
        }
        // Lane 0 loads the record for the whole subgroup (all lanes are active here).
        var r0 = vec4<f32>();
        var r1 = vec4<f32>();
        var r2 = vec4<f32>();
        var r3 = vec4<f32>();
        if lane == 0u {
            let o = tile_values[j] * (PROJ_STRIDE / 4u);
            r0 = projected[o];
            r1 = projected[o + 1u];
            r2 = projected[o + 2u];
            r3 = projected[o + 3u];
        }
        r0 = subgroupBroadcast(r0, 0u);
        r1 = subgroupBroadcast(r1, 0u);
        r2 = subgroupBroadcast(r2, 0u);
        r3 = subgroupBroadcast(r3, 0u);
        let mean = r0.xy;
        let conic = vec3<f32>(r0.zw, r1.x);
        let opacity = r1.y;
        let colour = vec3<f32>(r1.zw, r2.x);
        let n = r2.yzw;
        let dist = r3.x;
        let z = r3.y;
        // Branch-free: a pixel that is done, or that the entry misses, blends alpha 0.
        var alpha = cut_alpha_select(opacity * gaussian_weight(conic, centre - mean), params).x;
        let stop = !smooth_cut && t * (1.0 - alpha) < params.min_transmittance;
        done = done || stop;
        alpha = select(alpha, 0.0, done);
        let w = alpha * t;
        rgb += w * colour;
        normal += w * n;
        distance += w * dist;
        expected += w * z;
        let next = t * (1.0 - alpha);
        let hit = alpha > 0.0;
        median = select(median, z, hit && !median_found && next < 0.5);
        median_found = median_found || (hit && next < 0.5);
        last = select(last, j - start + 1u, hit);
        t = next;
    }
    if !inside {
        return;
    }
    if !planar {
        // The colour-only path leaves the planar outputs zero.
        normal = vec3<f32>(0.0);
        distance = 0.0;
        expected = 0.0;
        median = 0.0;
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
