// Backward of splat_rasterize.wgsl for one tile (TILE x TILE pixels, one workgroup): each pixel
// walks its own list back to front (common/splat_backward.wgsl) and adds every entry's
// gradient with its own atomics. The variant for adapters with subgroups,
// splat_rasterize_backward_subgroup.wgsl, sums a subgroup's pixels first.
#include "common/splat_backward.wgsl"

@compute @workgroup_size(16, 16)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let px = wid.xy * TILE + lid.xy;
    if px.x >= params.width || px.y >= params.height {
        return;
    }
    let tile = wid.y * params.tiles_x + wid.x;
    let start = ranges[2u * tile];
    let planar = (params.flags & FLAG_PLANAR) != 0u;
    let centre = vec2<f32>(px) + 0.5;
    let up = upstream_at(px, planar);
    var behind = behind_start(px);
    for (var e = last_entry[px.y * params.width + px.x]; e > 0u; e--) {
        let g = tile_values[start + e - 1u];
        var grad = EntryGrad();
        if entry_backward(load_record(g), centre, up, planar, &behind, &grad, true) {
            add_entry(g, grad);
        }
    }
}
