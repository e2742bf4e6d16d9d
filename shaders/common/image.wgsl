// Single-channel f32 images stored row-major in storage buffers.

// Mirrors gpu struct `ImageDims` (worker/src/mvs/pyramid.rs).
struct ImageDims {
    width: u32,
    height: u32,
    src_width: u32,
    src_height: u32,
}

// Row-major index of (x, y) clamped to the image: clamp-to-edge addressing.
fn clamped_index(x: i32, y: i32, width: u32, height: u32) -> u32 {
    let cx = clamp(x, 0, i32(width) - 1);
    let cy = clamp(y, 0, i32(height) - 1);
    return u32(cy) * width + u32(cx);
}

// Rec. 601 luma of linear-coded RGB in [0, 1], the grey value PatchMatch matches on.
fn luma(rgb: vec3<f32>) -> f32 {
    return 0.299 * rgb.r + 0.587 * rgb.g + 0.114 * rgb.b;
}
