// Shared definitions of the planar Gaussian rasterizer (worker/src/splat/render/).
//
// Conventions (ARCHITECTURE.md, "Planar Gaussians"): world-to-camera x_c = R x_w + t (COLMAP), camera x right, y down,
// z forward; pixel (u, v) has its centre at (u + 0.5, v + 0.5) in the continuous coordinates the
// principal point (cx, cy) is given in. Quaternions are (w, x, y, z).
#include "common/finite.wgsl"

// Mirrors Rust `SplatParams` (worker/src/splat/render/params.rs).
struct SplatParams {
    width: u32,
    height: u32,
    tiles_x: u32,
    tiles_y: u32,
    n_gaussians: u32,
    // Number of SH coefficients per colour channel: (degree + 1)^2.
    sh_coeffs: u32,
    flags: u32,
    // SH coefficients evaluated (<= sh_coeffs): training raises the degree over time while
    // the records keep their full layout.
    sh_active: u32,
    // fx, fy, cx, cy
    k: vec4<f32>,
    // Rows of [R | t].
    w2c0: vec4<f32>,
    w2c1: vec4<f32>,
    w2c2: vec4<f32>,
    // Camera centre in world coordinates (xyz).
    centre: vec4<f32>,
    // Background colour (rgb).
    background: vec4<f32>,
    near: f32,
    alpha_threshold: f32,
    min_transmittance: f32,
    low_pass: f32,
    // Limits of x/z and y/z for the EWA Jacobian (1.3x the image, from the real principal point).
    limits: vec4<f32>,
}

// Outputs of the planar path (normal, distance, depths); off = the standard 3DGS colour path.
const FLAG_PLANAR: u32 = 1u;
// Continuous alpha cut-off and no early termination, so finite differences see a smooth
// function: alpha = (o g - tau) / (1 - tau) instead of the step at tau.
const FLAG_SMOOTH: u32 = 2u;

// Per-Gaussian projected record (stride PROJ_STRIDE f32):
// 0-1 mean2d, 2-4 conic (a, b, c), 5 opacity, 6-8 rgb, 9-11 normal, 12 distance, 13 depth z,
// 14 d2 = 2 ln(o / tau), the squared Mahalanobis radius where o g falls to tau. In the backward's
// gradient records slots 14-15 hold the summed per-pixel |dL/d mean2d| instead
// (common/splat_backward.wgsl).
const PROJ_STRIDE: u32 = 16u;
// Per-pixel render record (stride OUT_STRIDE f32): 0-2 rgb, 3 alpha, 4-6 normal, 7 distance,
// 8 depth D/(-N.r), 9 expected depth, 10 median depth, 11 final transmittance.
const OUT_STRIDE: u32 = 12u;
// Tile side in pixels; the rasterizer composes its kernels with the device's size
// (worker/src/splat/render/params.rs, `default_tile`).
const TILE: u32 = 16u;

fn sigmoid(x: f32) -> f32 {
    return 1.0 / (1.0 + exp(-x));
}

// Rotation matrix (columns) of a unit quaternion (w, x, y, z).
fn quat_to_mat(q: vec4<f32>) -> mat3x3<f32> {
    let w = q.x;
    let x = q.y;
    let y = q.z;
    let z = q.w;
    // WGSL matrices are column-major: each vec3 is a column.
    return mat3x3<f32>(
        vec3<f32>(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)),
        vec3<f32>(2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)),
        vec3<f32>(2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)),
    );
}

fn world_to_camera(p: SplatParams) -> mat3x3<f32> {
    // Rows w2c0..2 of R, as columns of the transposed matrix.
    return transpose(mat3x3<f32>(p.w2c0.xyz, p.w2c1.xyz, p.w2c2.xyz));
}

// Real spherical-harmonic basis (degree <= 3) at unit direction d, the 3DGS/PLY convention.
fn sh_basis(d: vec3<f32>, k: u32) -> f32 {
    let x = d.x;
    let y = d.y;
    let z = d.z;
    switch k {
        case 0u: { return 0.28209479177387814; }
        case 1u: { return -0.4886025119029199 * y; }
        case 2u: { return 0.4886025119029199 * z; }
        case 3u: { return -0.4886025119029199 * x; }
        case 4u: { return 1.0925484305920792 * x * y; }
        case 5u: { return -1.0925484305920792 * y * z; }
        case 6u: { return 0.31539156525252005 * (2.0 * z * z - x * x - y * y); }
        case 7u: { return -1.0925484305920792 * x * z; }
        case 8u: { return 0.5462742152960396 * (x * x - y * y); }
        case 9u: { return -0.5900435899266435 * y * (3.0 * x * x - y * y); }
        case 10u: { return 2.890611442640554 * x * y * z; }
        case 11u: { return -0.4570457994644658 * y * (4.0 * z * z - x * x - y * y); }
        case 12u: { return 0.3731763325901154 * z * (2.0 * z * z - 3.0 * x * x - 3.0 * y * y); }
        case 13u: { return -0.4570457994644658 * x * (4.0 * z * z - x * x - y * y); }
        case 14u: { return 1.445305721320277 * z * (x * x - y * y); }
        default: { return -0.5900435899266435 * x * (x * x - 3.0 * y * y); }
    }
}

// Gradient of sh_basis(d, k) with respect to d, treating x, y, z as independent.
fn sh_basis_grad(d: vec3<f32>, k: u32) -> vec3<f32> {
    let x = d.x;
    let y = d.y;
    let z = d.z;
    switch k {
        case 1u: { return vec3<f32>(0.0, -0.4886025119029199, 0.0); }
        case 2u: { return vec3<f32>(0.0, 0.0, 0.4886025119029199); }
        case 3u: { return vec3<f32>(-0.4886025119029199, 0.0, 0.0); }
        case 4u: { return 1.0925484305920792 * vec3<f32>(y, x, 0.0); }
        case 5u: { return -1.0925484305920792 * vec3<f32>(0.0, z, y); }
        case 6u: { return 0.31539156525252005 * vec3<f32>(-2.0 * x, -2.0 * y, 4.0 * z); }
        case 7u: { return -1.0925484305920792 * vec3<f32>(z, 0.0, x); }
        case 8u: { return 0.5462742152960396 * vec3<f32>(2.0 * x, -2.0 * y, 0.0); }
        case 9u: { return -0.5900435899266435 * vec3<f32>(6.0 * x * y, 3.0 * x * x - 3.0 * y * y, 0.0); }
        case 10u: { return 2.890611442640554 * vec3<f32>(y * z, x * z, x * y); }
        case 11u: { return -0.4570457994644658 * vec3<f32>(-2.0 * x * y, 4.0 * z * z - x * x - 3.0 * y * y, 8.0 * y * z); }
        case 12u: { return 0.3731763325901154 * vec3<f32>(-6.0 * x * z, -6.0 * y * z, 6.0 * z * z - 3.0 * x * x - 3.0 * y * y); }
        case 13u: { return -0.4570457994644658 * vec3<f32>(4.0 * z * z - 3.0 * x * x - y * y, -2.0 * x * y, 8.0 * x * z); }
        case 14u: { return 1.445305721320277 * vec3<f32>(2.0 * x * z, -2.0 * y * z, x * x - y * y); }
        case 15u: { return -0.5900435899266435 * vec3<f32>(3.0 * x * x - 3.0 * y * y, -6.0 * x * y, 0.0); }
        default: { return vec3<f32>(0.0); }
    }
}

// Opacity of a projected Gaussian at a pixel before the cut-off: o * exp(power).
fn gaussian_weight(conic: vec3<f32>, d: vec2<f32>) -> f32 {
    let power = -0.5 * (conic.x * d.x * d.x + conic.z * d.y * d.y) - conic.y * d.x * d.y;
    return exp(power);
}

// cut_alpha without branches (the same values): on a CPU driver, assignments under a
// divergent branch cost masked stores.
fn cut_alpha_select(og: f32, p: SplatParams) -> vec2<f32> {
    let tau = p.alpha_threshold;
    let smooth_cut = (p.flags & FLAG_SMOOTH) != 0u;
    var a = select(og, (og - tau) / (1.0 - tau), smooth_cut);
    var da = select(1.0, 1.0 / (1.0 - tau), smooth_cut);
    let clamped = a > 0.99;
    a = select(a, 0.99, clamped);
    da = select(da, 0.0, clamped);
    return select(vec2<f32>(a, da), vec2<f32>(0.0), og < tau);
}

// Alpha after the cut-off (0 = skipped) and d alpha / d (o g) (0 where clamped or skipped).
fn cut_alpha(og: f32, p: SplatParams) -> vec2<f32> {
    let tau = p.alpha_threshold;
    if og < tau {
        return vec2<f32>(0.0, 0.0);
    }
    var a = og;
    var da = 1.0;
    if (p.flags & FLAG_SMOOTH) != 0u {
        a = (og - tau) / (1.0 - tau);
        da = 1.0 / (1.0 - tau);
    }
    if a > 0.99 {
        return vec2<f32>(0.99, 0.0);
    }
    return vec2<f32>(a, da);
}

// The camera-frame ray through the centre of pixel (u, v), with z = 1.
fn pixel_ray(u: u32, v: u32, p: SplatParams) -> vec3<f32> {
    return vec3<f32>(
        (f32(u) + 0.5 - p.k.z) / p.k.x,
        (f32(v) + 0.5 - p.k.w) / p.k.y,
        1.0,
    );
}

// Below this |N.r| (N is blended, so its length is at most the pixel's alpha) the unbiased depth
// is undefined and written as 0, with zero gradient.
const DEPTH_MIN_DENOMINATOR: f32 = 1e-6;

// Whether any pixel centre of tile `tile` can see o * g >= tau, i.e. whether the ellipse
// d^T Q d <= d2 (d = pixel - mean, Q the conic, d2 = 2 ln(o / tau)) meets the box of the
// tile's pixel centres. Exact up to a small conservative margin (0.05 px on the box, 0.1 % on
// d2) that covers f32 rounding against the rasterizer's own test: outside the box the
// minimum of the quadratic form lies on an edge, where it is a clamped 1-D minimum.
fn tile_touched(mean: vec2<f32>, conic: vec3<f32>, d2: f32, tile: vec2<u32>) -> bool {
    let lo = vec2<f32>(tile * TILE) + 0.5 - 0.05 - mean;
    let hi = vec2<f32>(tile * TILE) + (f32(TILE) - 0.5) + 0.05 - mean;
    if lo.x <= 0.0 && hi.x >= 0.0 && lo.y <= 0.0 && hi.y >= 0.0 {
        return true;
    }
    let a = conic.x;
    let b = conic.y;
    let c = conic.z;
    var best = 3.0e38;
    for (var e = 0u; e < 2u; e++) {
        // Vertical edges: dx fixed, best dy = -b dx / c.
        let dx = select(lo.x, hi.x, e == 1u);
        let dy = clamp(-b * dx / c, lo.y, hi.y);
        best = min(best, a * dx * dx + 2.0 * b * dx * dy + c * dy * dy);
        // Horizontal edges: dy fixed, best dx = -b dy / a.
        let ey = select(lo.y, hi.y, e == 1u);
        let ex = clamp(-b * ey / a, lo.x, hi.x);
        best = min(best, a * ex * ex + 2.0 * b * ex * ey + c * ey * ey);
    }
    return best <= d2 * 1.001 + 1e-3;
}
