// Backward of splat_rasterize.wgsl for one tile, on adapters with subgroups. A subgroup's
// pixels all lie in one tile and so share one list: they walk it in lockstep from the
// longest of their walks, each pixel taking part in the entries its own walk reached
// (common/splat_backward.wgsl), and the subgroup sums each entry's gradient before lane 0
// adds it. That is one set of atomics per entry and subgroup instead of per pixel (as gsplat
// reduces per warp): atomics on the same few Gaussians are what the per-pixel kernel spends
// most of its time on, on a CPU as on a GPU. Lane 0 also loads each entry's record for the
// subgroup and broadcasts it: on a CPU driver every storage load is a pass over the active
// lanes. Same gradients up to the order of the sums. One 1-D workgroup of TILE x TILE pixels
// per tile (WGSL has no subgroup lane id in a 2-D workgroup).
#include "common/splat_backward.wgsl"

@compute @workgroup_size(TILE * TILE)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_index) index: u32,
    @builtin(subgroup_invocation_id) lane: u32,
) {
    // No early return: every lane stays for the subgroup operations; a pixel past the image
    // edge walks nothing.
    let px = wid.xy * TILE + vec2<u32>(index % TILE, index / TILE);
    let inside = px.x < params.width && px.y < params.height;
    let tile = wid.y * params.tiles_x + wid.x;
    let start = ranges[2u * tile];
    let planar = (params.flags & FLAG_PLANAR) != 0u;
    let centre = vec2<f32>(px) + 0.5;
    var up = Upstream();
    var behind = Behind();
    var count = 0u;
    if inside {
        up = upstream_at(px, planar);
        behind = behind_start(px);
        count = last_entry[px.y * params.width + px.x];
    }
    for (var e = subgroupMax(count); e > 0u; e--) {
        // Lane 0 loads the entry (all lanes are active here) and keeps its id for the adds.
        var g = 0u;
        var r0 = vec4<f32>();
        var r1 = vec4<f32>();
        var r2 = vec4<f32>();
        var r3 = vec4<f32>();
        if lane == 0u {
            g = tile_values[start + e - 1u];
            let o = g * (PROJ_STRIDE / 4u);
            r0 = projected[o];
            r1 = projected[o + 1u];
            r2 = projected[o + 2u];
            r3 = projected[o + 3u];
        }
        let record = unpack_record(
            subgroupBroadcast(r0, 0u),
            subgroupBroadcast(r1, 0u),
            subgroupBroadcast(r2, 0u),
            subgroupBroadcast(r3, 0u),
        );
        var grad = EntryGrad();
        let hit = entry_backward(record, centre, up, planar, &behind, &grad, e <= count);
        if subgroupAny(hit) {
            var sum = EntryGrad();
            sum.mean = subgroup_sum_v2(grad.mean);
            sum.mean_abs = subgroup_sum_v2(grad.mean_abs);
            sum.conic = subgroup_sum_v3(grad.conic);
            sum.opacity = subgroup_sum_f(grad.opacity);
            sum.rgb = subgroup_sum_v3(grad.rgb);
            if planar {
                sum.normal = subgroup_sum_v3(grad.normal);
                sum.distance = subgroup_sum_f(grad.distance);
                sum.z = subgroup_sum_f(grad.z);
            }
            if lane == 0u {
                add_entry(g, sum);
            }
        }
    }
}

// The subgroup's sums. On a CPU driver with one fixed subgroup size the rasterizer replaces
// each body with the sum of that many constant-lane broadcasts (Rasterizer::build): there a
// subgroupAdd is a loop over the lanes, a broadcast from a constant lane one extract.
fn subgroup_sum_f(x: f32) -> f32 {
    return subgroupAdd(x);
}

fn subgroup_sum_v2(x: vec2<f32>) -> vec2<f32> {
    return subgroupAdd(x);
}

fn subgroup_sum_v3(x: vec3<f32>) -> vec3<f32> {
    return subgroupAdd(x);
}
