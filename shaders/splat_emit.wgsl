// Writes one (tile id, Gaussian id) intersection per overlapped tile, in depth order: Gaussian
// depth_order[s] owns the slots [offsets[s], offsets[s] + count). The stable sort by tile id
// that follows keeps the depth order inside each tile. Only tiles the splat's ellipse meets are
// written (tile_touched, as in splat_project.wgsl). Should rounding ever make this pass find
// fewer tiles than the count, the leftover slots get the key n_tiles, which sorts after every
// tile and which splat_tile_ranges.wgsl ignores.
#include "common/splat.wgsl"
#include "common/dispatch.wgsl"
#include "common/tiles.wgsl"


@group(0) @binding(0) var<uniform> params: CountParams;
@group(0) @binding(1) var<storage, read> depth_order: array<u32>;
@group(0) @binding(2) var<storage, read> offsets: array<u32>;
@group(0) @binding(3) var<storage, read> tile_rect: array<u32>;
@group(0) @binding(4) var<storage, read_write> tile_keys: array<u32>;
@group(0) @binding(5) var<storage, read_write> tile_values: array<u32>;
@group(0) @binding(6) var<storage, read> projected: array<f32>;

const WORKGROUP: u32 = 256u;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let s = linear_index(wid, nwg, lid, WORKGROUP);
    if s >= params.n {
        return;
    }
    let g = depth_order[s];
    var slot = offsets[s];
    let end_all = offsets[s + 1u];
    let x0 = tile_rect[4u * g];
    let y0 = tile_rect[4u * g + 1u];
    let x1 = tile_rect[4u * g + 2u];
    let y1 = tile_rect[4u * g + 3u];
    let o = g * PROJ_STRIDE;
    let mean = vec2<f32>(projected[o], projected[o + 1u]);
    let conic = vec3<f32>(projected[o + 2u], projected[o + 3u], projected[o + 4u]);
    let d2 = projected[o + 14u];
    // A bounded render's buffers may hold fewer slots than the count: the slots past them (the
    // farthest Gaussians in depth order) are dropped.
    let end = min(end_all, arrayLength(&tile_keys));
    for (var y = y0; y < y1; y++) {
        for (var x = x0; x < x1; x++) {
            if slot < end && tile_touched(mean, conic, d2, vec2<u32>(x, y)) {
                tile_keys[slot] = y * params.tiles_x + x;
                tile_values[slot] = g;
                slot++;
            }
        }
    }
    for (; slot < end; slot++) {
        tile_keys[slot] = params.n_tiles;
        tile_values[slot] = g;
    }
}
