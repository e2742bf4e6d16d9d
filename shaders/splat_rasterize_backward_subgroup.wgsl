// Backward of splat_rasterize.wgsl for one tile, on adapters with subgroups. A subgroup's
// pixels all lie in one tile and so share one list: they walk it in lockstep from the
// longest of their walks, each pixel taking part in the entries its own walk reached
// (common/splat_backward.wgsl), and the subgroup sums each entry's gradient before one lane
// adds it. That is one set of atomics per entry and subgroup instead of per pixel (as gsplat
// reduces per warp): atomics on the same few Gaussians are what the per-pixel kernel spends
// most of its time on, on a CPU as on a GPU. Same gradients up to the order of the sums.
#include "common/splat_backward.wgsl"

@compute @workgroup_size(16, 16)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
    @builtin(local_invocation_index) index: u32,
) {
    // No early return: every lane stays for the subgroup operations; a pixel past the image
    // edge walks nothing.
    let px = wid.xy * TILE + lid.xy;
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
    // The lowest active lane adds the sums (lane 0 need not be active in a partial subgroup;
    // WGSL has no subgroup lane id in a 2-D workgroup).
    let lead = subgroupBroadcastFirst(index) == index;
    for (var e = subgroupMax(count); e > 0u; e--) {
        let g = tile_values[start + e - 1u];
        var grad = EntryGrad();
        var hit = false;
        if e <= count {
            hit = entry_backward(g, centre, up, planar, &behind, &grad);
        }
        if subgroupAny(hit) {
            var sum = EntryGrad();
            sum.mean = subgroupAdd(grad.mean);
            sum.mean_abs = subgroupAdd(grad.mean_abs);
            sum.conic = subgroupAdd(grad.conic);
            sum.opacity = subgroupAdd(grad.opacity);
            sum.rgb = subgroupAdd(grad.rgb);
            if planar {
                sum.normal = subgroupAdd(grad.normal);
                sum.distance = subgroupAdd(grad.distance);
                sum.z = subgroupAdd(grad.z);
            }
            if lead {
                add_entry(g, sum);
            }
        }
    }
}
