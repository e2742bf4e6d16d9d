// Projects every Gaussian into the view: EWA splat (conic), SH colour, planar normal and plane
// distance, the tile rectangle it overlaps and its exact tile count, and its depth sort key.
// Culled Gaussians (behind the near plane, non-finite, below the alpha threshold everywhere, off
// screen) get count 0 and the largest key, so they sort last and emit nothing.
#include "common/splat.wgsl"
#include "common/splat_records.wgsl"
#include "common/dispatch.wgsl"

@group(0) @binding(3) var<storage, read_write> projected: array<f32>;
// Tile rectangle [x0, x1) x [y0, y1) per Gaussian (its bounding box; the count is exact).
@group(0) @binding(4) var<storage, read_write> tile_rect: array<u32>;
@group(0) @binding(5) var<storage, read_write> tile_counts: array<u32>;
@group(0) @binding(6) var<storage, read_write> depth_keys: array<u32>;
@group(0) @binding(7) var<storage, read_write> depth_values: array<u32>;

const WORKGROUP: u32 = 256u;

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
    tile_counts[i] = 0u;
    depth_keys[i] = 0xffffffffu;
    depth_values[i] = i;
    for (var c = 0u; c < 4u; c++) {
        tile_rect[4u * i + c] = 0u;
    }
    for (var c = 0u; c < PROJ_STRIDE; c++) {
        projected[i * PROJ_STRIDE + c] = 0.0;
    }

    let g = load_gaussian(j);
    let geo = project_gaussian(g, params);
    if !geo.visible {
        return;
    }
    // View-dependent colour from the SH coefficients (3DGS: max(SH(dir) + 0.5, 0)).
    let dir = normalize(g.mean - params.centre.xyz);
    let sh = j * gaussian_stride(params.sh_coeffs) + SH_OFFSET;
    var rgb = vec3<f32>(0.5);
    for (var k = 0u; k < params.sh_active; k++) {
        let b = sh_basis(dir, k);
        rgb += b * vec3<f32>(gaussians[sh + 3u * k], gaussians[sh + 3u * k + 1u], gaussians[sh + 3u * k + 2u]);
    }
    // Checked before the clamp: max(NaN, 0) may well be 0.
    if !finite3(rgb) {
        return;
    }
    rgb = max(rgb, vec3<f32>(0.0));

    // Tile rectangle of the region where o * g >= tau: the ellipse d^2 <= 2 ln(o / tau), whose
    // bounding box has half-widths sqrt(d2 * cov_xx), sqrt(d2 * cov_yy). One pixel of margin
    // keeps it conservative under rounding; the rasterizer's alpha test decides per pixel.
    let d2 = 2.0 * log(geo.opacity / params.alpha_threshold);
    let ext = sqrt(d2 * vec2<f32>(geo.cov2d.x, geo.cov2d.z)) + 1.0;
    let tiles = vec2<f32>(f32(params.tiles_x), f32(params.tiles_y));
    let lo = clamp(floor((geo.mean2d - ext) / f32(TILE)), vec2<f32>(0.0), tiles);
    let hi = clamp(floor((geo.mean2d + ext) / f32(TILE)) + 1.0, vec2<f32>(0.0), tiles);
    if lo.x >= hi.x || lo.y >= hi.y {
        return;
    }
    let r = vec4<u32>(vec2<u32>(lo), vec2<u32>(hi));
    // The exact count: tiles of the rectangle the ellipse really meets (splat_emit.wgsl runs
    // the same test on the same stored values).
    var count = 0u;
    for (var ty = r.y; ty < r.w; ty++) {
        for (var tx = r.x; tx < r.z; tx++) {
            count += u32(tile_touched(geo.mean2d, geo.conic, d2, vec2<u32>(tx, ty)));
        }
    }
    if count == 0u {
        return;
    }
    tile_rect[4u * i] = r.x;
    tile_rect[4u * i + 1u] = r.y;
    tile_rect[4u * i + 2u] = r.z;
    tile_rect[4u * i + 3u] = r.w;
    tile_counts[i] = count;
    depth_keys[i] = bitcast<u32>(geo.mean_cam.z);

    let o = i * PROJ_STRIDE;
    projected[o] = geo.mean2d.x;
    projected[o + 1u] = geo.mean2d.y;
    projected[o + 2u] = geo.conic.x;
    projected[o + 3u] = geo.conic.y;
    projected[o + 4u] = geo.conic.z;
    projected[o + 5u] = geo.opacity;
    projected[o + 6u] = rgb.x;
    projected[o + 7u] = rgb.y;
    projected[o + 8u] = rgb.z;
    projected[o + 9u] = geo.normal.x;
    projected[o + 10u] = geo.normal.y;
    projected[o + 11u] = geo.normal.z;
    projected[o + 12u] = geo.distance;
    projected[o + 13u] = geo.mean_cam.z;
    projected[o + 14u] = d2;
}
