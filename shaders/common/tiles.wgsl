// The uniform of the rasterizer's per-intersection passes (splat_gather_counts, splat_emit,
// splat_tile_ranges). Mirrors `CountParams` in worker/src/splat/render/params.rs.
struct CountParams {
    // Items this pass covers (Gaussians or intersections).
    n: u32,
    tiles_x: u32,
    n_tiles: u32,
    _pad0: u32,
}
