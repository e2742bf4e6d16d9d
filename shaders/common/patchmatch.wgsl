// PatchMatch MVS state, bindings and matching cost, shared by the patchmatch_* kernels (the
// NCC itself is binding-free in common/ncc.wgsl). CPU twin of the cost: mvs::patchmatch::cpu.
// ARCHITECTURE.md, "MVS".
//
// A hypothesis at reference pixel p is a plane: camera-frame normal n (facing the camera) and
// the depth d along the optical axis at p's centre. The plane is nᵀX = ρ with ρ = d·(n·r_p),
// r_p = K⁻¹[p + 0.5, 1]; its depth at any pixel q is ρ / (n·r_q) (plane-induced transfer).

#include "common/ncc.wgsl"

// Mirrors gpu struct `PatchMatchParams` (worker/src/mvs/patchmatch/gpu.rs).
struct PatchMatchParams {
    width: u32,
    height: u32,
    n_src: u32,
    top_k: u32,
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    depth_min: f32,
    depth_max: f32,
    sigma_color: f32,
    bad_cost: f32,
    colour: u32,
    seed: u32,
    perturbation: f32,
    geom_weight: f32,
    geom_max: f32,
    flags: u32,
    iteration: u32,
    sigma_spatial: f32,
}

// Mirrors gpu struct `SourceCamera`: rows of [R | t] from reference to source camera and
// back, the source intrinsics at this level, and where its pixels start in the buffers.
struct SourceCamera {
    ref_to_src0: vec4<f32>,
    ref_to_src1: vec4<f32>,
    ref_to_src2: vec4<f32>,
    src_to_ref0: vec4<f32>,
    src_to_ref1: vec4<f32>,
    src_to_ref2: vec4<f32>,
    k: vec4<f32>,
    // width, height, offset of its pixels in src_images / src_depths, unused
    size: vec4<u32>,
}

const FLAG_GEOMETRIC: u32 = 1u;
const MAX_SOURCES: u32 = 8u;
const WINDOW_RADIUS: i32 = 4;
const WINDOW_STEP: i32 = 2;
const MIN_VARIANCE: f32 = 1e-5;

@group(0) @binding(0) var<uniform> params: PatchMatchParams;
@group(0) @binding(1) var<storage, read> sources: array<SourceCamera>;
@group(0) @binding(2) var<storage, read> ref_image: array<f32>;
@group(0) @binding(3) var<storage, read> src_images: array<f32>;
@group(0) @binding(4) var<storage, read_write> planes: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> costs: array<f32>;
@group(0) @binding(6) var<storage, read> src_depths: array<f32>;

fn ref_ray(px: vec2<f32>) -> vec3<f32> {
    return vec3<f32>((px.x - params.cx) / params.fx, (px.y - params.cy) / params.fy, 1.0);
}

fn ref_pixel(x: i32, y: i32) -> f32 {
    let cx = clamp(x, 0, i32(params.width) - 1);
    let cy = clamp(y, 0, i32(params.height) - 1);
    return ref_image[u32(cy) * params.width + u32(cx)];
}

// Bilinear sample of source image s at continuous pixel coordinates, clamp-to-edge.
fn src_sample(s: SourceCamera, uv: vec2<f32>) -> f32 {
    let w = i32(s.size.x);
    let h = i32(s.size.y);
    let f = uv - vec2<f32>(0.5, 0.5);
    let x0f = floor(f.x);
    let y0f = floor(f.y);
    let ax = f.x - x0f;
    let ay = f.y - y0f;
    let x0 = clamp(i32(x0f), 0, w - 1);
    let x1 = clamp(i32(x0f) + 1, 0, w - 1);
    let y0 = clamp(i32(y0f), 0, h - 1);
    let y1 = clamp(i32(y0f) + 1, 0, h - 1);
    let o = s.size.z;
    let top = src_images[o + u32(y0 * w + x0)] * (1.0 - ax) + src_images[o + u32(y0 * w + x1)] * ax;
    let bottom = src_images[o + u32(y1 * w + x0)] * (1.0 - ax) + src_images[o + u32(y1 * w + x1)] * ax;
    return top * (1.0 - ay) + bottom * ay;
}

// A row vector acting on camera rays r = K⁻¹(q, 1) rewritten to act on pixels (q, 1).
fn to_pixel_row(h: vec3<f32>) -> vec3<f32> {
    let a = h.x / params.fx;
    let b = h.y / params.fy;
    return vec3<f32>(a, b, h.z - a * params.cx - b * params.cy);
}

fn rows_mul(r0: vec4<f32>, r1: vec4<f32>, r2: vec4<f32>, x: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(dot(r0.xyz, x) + r0.w, dot(r1.xyz, x) + r1.w, dot(r2.xyz, x) + r2.w);
}

// Pixel of reference-frame point x in source s; x = (-1, -1) when it is behind the source or
// outside its image.
fn project_to_source(s: SourceCamera, x: vec3<f32>) -> vec2<f32> {
    let xs = rows_mul(s.ref_to_src0, s.ref_to_src1, s.ref_to_src2, x);
    if xs.z <= 0.0 {
        return vec2<f32>(-1.0, -1.0);
    }
    let uv = vec2<f32>(s.k.x * xs.x / xs.z + s.k.z, s.k.y * xs.y / xs.z + s.k.w);
    if uv.x < 0.0 || uv.y < 0.0 || uv.x >= f32(s.size.x) || uv.y >= f32(s.size.y) {
        return vec2<f32>(-1.0, -1.0);
    }
    return uv;
}

// Forward-backward reprojection error (pixels) of the reference point x_ref through source s's
// depth map, capped at geom_max; geom_max when the source has no depth there.
fn geometric_error(s: SourceCamera, x_ref: vec3<f32>, px: vec2<f32>) -> f32 {
    let uv = project_to_source(s, x_ref);
    if uv.x < 0.0 {
        return params.geom_max;
    }
    let ix = u32(uv.x);
    let iy = u32(uv.y);
    let ds = src_depths[s.size.z + iy * s.size.x + ix];
    if !(ds > 0.0) {
        return params.geom_max;
    }
    let centre = vec2<f32>(f32(ix) + 0.5, f32(iy) + 0.5);
    let xs_back = ds * vec3<f32>((centre.x - s.k.z) / s.k.x, (centre.y - s.k.w) / s.k.y, 1.0);
    let xr = rows_mul(s.src_to_ref0, s.src_to_ref1, s.src_to_ref2, xs_back);
    if xr.z <= 0.0 {
        return params.geom_max;
    }
    let back = vec2<f32>(params.fx * xr.x / xr.z + params.cx, params.fy * xr.y / xr.z + params.cy);
    return min(length(back - px), params.geom_max);
}

// The reference window of the current pixel: bilateral weights, grey values, and their
// weighted mean and variance. They do not depend on the hypothesis or the source, so each
// invocation computes them once (load_ref_window) for all the costs it evaluates.
const WINDOW_TAPS: u32 = 25u;
var<private> win_w: array<f32, 25>;
var<private> win_v: array<f32, 25>;
var<private> win_sum_w: f32;
var<private> win_mean: f32;
var<private> win_var: f32;

fn load_ref_window(x: i32, y: i32) {
    let centre_i = ref_pixel(x, y);
    let inv_2ss = 1.0 / (2.0 * params.sigma_spatial * params.sigma_spatial);
    let inv_2sc = 1.0 / (2.0 * params.sigma_color * params.sigma_color);
    var sw = 0.0;
    var sr = 0.0;
    var srr = 0.0;
    var t = 0u;
    for (var dy = -WINDOW_RADIUS; dy <= WINDOW_RADIUS; dy += WINDOW_STEP) {
        for (var dx = -WINDOW_RADIUS; dx <= WINDOW_RADIUS; dx += WINDOW_STEP) {
            let ir = ref_pixel(x + dx, y + dy);
            let di = ir - centre_i;
            let w = exp(-f32(dx * dx + dy * dy) * inv_2ss - di * di * inv_2sc);
            win_w[t] = w;
            win_v[t] = ir;
            sw += w;
            sr += w * ir;
            srr += w * ir * ir;
            t++;
        }
    }
    let m = weighted_moments(sw, sr, srr);
    win_sum_w = sw;
    win_mean = m.mean;
    win_var = m.variance;
}

// Bilateral-weighted ZNCC cost (1 − NCC, in [0, 2]) of plane (n, d) at pixel (x, y) against
// source s, using the window from load_ref_window(x, y); bad_cost when the plane is
// degenerate, the centre projects outside the source or behind it, or either window is
// untextured.
fn view_cost(si: u32, x: i32, y: i32, n: vec3<f32>, d: f32) -> f32 {
    let s = sources[si];
    let px = vec2<f32>(f32(x) + 0.5, f32(y) + 0.5);
    let rho = d * dot(n, ref_ray(px));
    if abs(rho) < 1e-8 || win_var < MIN_VARIANCE {
        return params.bad_cost;
    }
    if project_to_source(s, ref_ray(px) * d).x < 0.0 {
        return params.bad_cost;
    }
    // Plane-induced homography from reference to source pixel coordinates,
    // H = K_s (R + t nᵀ/ρ) K_r⁻¹, and n' with n·r_q = n'·(q, 1). X_s = (ρ / n·r_q) (R + t nᵀ/ρ) r_q,
    // so the tap is in front of the source when ρ · (n·r_q) · h.z > 0.
    let inv_rho = 1.0 / rho;
    let m0 = s.ref_to_src0.xyz + (s.ref_to_src0.w * inv_rho) * n;
    let m1 = s.ref_to_src1.xyz + (s.ref_to_src1.w * inv_rho) * n;
    let m2 = s.ref_to_src2.xyz + (s.ref_to_src2.w * inv_rho) * n;
    let h0 = to_pixel_row(s.k.x * m0 + s.k.z * m2);
    let h1 = to_pixel_row(s.k.y * m1 + s.k.w * m2);
    let h2 = to_pixel_row(m2);
    let np = to_pixel_row(n);
    var ss = 0.0;
    var sss = 0.0;
    var srs = 0.0;
    var t = 0u;
    for (var dy = -WINDOW_RADIUS; dy <= WINDOW_RADIUS; dy += WINDOW_STEP) {
        for (var dx = -WINDOW_RADIUS; dx <= WINDOW_RADIUS; dx += WINDOW_STEP) {
            let q = vec3<f32>(f32(x + dx) + 0.5, f32(y + dy) + 0.5, 1.0);
            let nq = dot(np, q);
            let hz = dot(h2, q);
            if abs(nq) < 1e-8 || rho * nq * hz <= 0.0 {
                return params.bad_cost;
            }
            let inv_hz = 1.0 / hz;
            let uv = vec2<f32>(dot(h0, q) * inv_hz, dot(h1, q) * inv_hz);
            let is = src_sample(s, uv);
            let w = win_w[t];
            ss += w * is;
            sss += w * is * is;
            srs += w * win_v[t] * is;
            t++;
        }
    }
    let src = weighted_moments(win_sum_w, ss, sss);
    if src.variance < MIN_VARIANCE {
        return params.bad_cost;
    }
    let ncc = weighted_ncc(win_sum_w, WeightedMoments(win_mean, win_var), src, srs);
    return clamp(1.0 - ncc, 0.0, 2.0);
}

// Multi-view cost: mean of the top_k lowest per-view costs, each with the geometric term
// 0.1·min(4, reprojection error) added in geometric passes. Non-finite planes cost bad_cost.
// Requires load_ref_window(x, y).
fn hypothesis_cost(x: i32, y: i32, n: vec3<f32>, d: f32) -> f32 {
    if !(d > 0.0) || !(abs(dot(n, n) - 1.0) < 1e-3) {
        return params.bad_cost;
    }
    var c: array<f32, 8>;
    let count = min(params.n_src, MAX_SOURCES);
    let geometric = (params.flags & FLAG_GEOMETRIC) != 0u;
    let px = vec2<f32>(f32(x) + 0.5, f32(y) + 0.5);
    let x_ref = ref_ray(px) * d;
    for (var i = 0u; i < count; i++) {
        var ci = view_cost(i, x, y, n, d);
        if geometric {
            ci += params.geom_weight * geometric_error(sources[i], x_ref, px);
        }
        c[i] = ci;
    }
    // Partial selection sort: the k smallest first.
    let k = max(1u, min(params.top_k, count));
    var total = 0.0;
    for (var i = 0u; i < k; i++) {
        var best = i;
        for (var j = i + 1u; j < count; j++) {
            if c[j] < c[best] {
                best = j;
            }
        }
        let t = c[i];
        c[i] = c[best];
        c[best] = t;
        total += c[i];
    }
    if count == 0u {
        return params.bad_cost;
    }
    return total / f32(k);
}

// Stateless random numbers: PCG hash of pixel, iteration, seed and a per-draw salt.
fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn random01(x: u32, y: u32, salt: u32) -> f32 {
    let h = pcg(x ^ pcg(y ^ pcg(params.seed ^ pcg(params.iteration * 16u + salt))));
    return f32(h >> 8u) / 16777216.0;
}

// A normal from two uniforms, flipped to face the camera along ray r.
fn random_normal(u: f32, v: f32, r: vec3<f32>) -> vec3<f32> {
    let z = 2.0 * u - 1.0;
    let phi = 6.2831853 * v;
    let s = sqrt(max(0.0, 1.0 - z * z));
    let n = vec3<f32>(s * cos(phi), s * sin(phi), z);
    return select(n, -n, dot(n, r) > 0.0);
}

// Depth uniform in inverse depth over [depth_min, depth_max].
fn random_depth(u: f32) -> f32 {
    let inv = mix(1.0 / params.depth_max, 1.0 / params.depth_min, u);
    return 1.0 / inv;
}
