// The backward of one entry of a pixel's list, shared by splat_rasterize_backward.wgsl (one
// pixel's atomics per entry) and splat_rasterize_backward_subgroup.wgsl (a subgroup's sum per
// entry). Both walk the list back to front, restoring the transmittance
// T_i = T_(i+1) / (1 - alpha_i), and accumulate dL/d(projected record) of every contributing
// Gaussian (mean2d, conic, opacity, rgb, normal, distance, depth) into record slots 0-13, and
// into slots 14-15 the per-pixel absolute values of the mean2d gradient, summed (AbsGS's
// statistic, which PGSR densifies by: pixels pulling a large Gaussian in opposite directions
// cancel in slots 0-1 but not there; nothing backpropagates from them).
//
// For a blended channel C = sum_i f_i alpha_i T_i + T_final bg, with B_i the value "behind" i,
// B_(i-1) = alpha_i f_i + (1 - alpha_i) B_i and B_last = bg:
//   dC/df_i = alpha_i T_i,   dC/dalpha_i = T_i (f_i - B_i).
// Alpha is the channel with f = 1, bg = 0. The unbiased depth z = D / (-N.r) is folded into the
// N and D gradients first: dz/dD = 1 / (-N.r), dz/dN = D r / (N.r)^2.
//
// The bindings of both kernels are declared here; the gradient accumulation is
// common/splat_grad_cas.wgsl (binding 7), replaced by common/splat_grad_native.wgsl on adapters
// with float atomics.
#include "common/splat.wgsl"
#include "common/splat_grad_cas.wgsl"

@group(0) @binding(0) var<uniform> params: SplatParams;
@group(0) @binding(1) var<storage, read> ranges: array<u32>;
@group(0) @binding(2) var<storage, read> tile_values: array<u32>;
// The projected records as vec4s (PROJ_STRIDE / 4 per Gaussian): one load per four floats.
@group(0) @binding(3) var<storage, read> projected: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> image: array<f32>;
@group(0) @binding(5) var<storage, read> last_entry: array<u32>;
@group(0) @binding(6) var<storage, read> grad_image: array<f32>;

// dL/d(channel) of one pixel.
struct Upstream {
    rgb: vec3<f32>,
    alpha: f32,
    normal: vec3<f32>,
    distance: f32,
    expected: f32,
}

// What the walk has blended behind the current entry, and the transmittance in front of it.
struct Behind {
    rgb: vec3<f32>,
    alpha: f32,
    normal: vec3<f32>,
    distance: f32,
    z: f32,
    t: f32,
}

// dL/d(projected record) of one entry for one pixel (record slots 0-13), and |dL/d mean2d|
// (slots 14-15).
struct EntryGrad {
    mean: vec2<f32>,
    mean_abs: vec2<f32>,
    conic: vec3<f32>,
    opacity: f32,
    rgb: vec3<f32>,
    normal: vec3<f32>,
    distance: f32,
    z: f32,
}

// The fields of one projected record the backward reads (slots 0-13).
struct Record {
    mean: vec2<f32>,
    conic: vec3<f32>,
    opacity: f32,
    rgb: vec3<f32>,
    normal: vec3<f32>,
    distance: f32,
    z: f32,
}

// A record from its four vec4s.
fn unpack_record(r0: vec4<f32>, r1: vec4<f32>, r2: vec4<f32>, r3: vec4<f32>) -> Record {
    return Record(r0.xy, vec3<f32>(r0.zw, r1.x), r1.y, vec3<f32>(r1.zw, r2.x), r2.yzw, r3.x, r3.y);
}

fn load_record(g: u32) -> Record {
    let o = g * (PROJ_STRIDE / 4u);
    return unpack_record(projected[o], projected[o + 1u], projected[o + 2u], projected[o + 3u]);
}

fn upstream_at(px: vec2<u32>, planar: bool) -> Upstream {
    let b = (px.y * params.width + px.x) * OUT_STRIDE;
    var up = Upstream();
    up.rgb = vec3<f32>(grad_image[b], grad_image[b + 1u], grad_image[b + 2u]);
    up.alpha = grad_image[b + 3u];
    if planar {
        up.normal = vec3<f32>(grad_image[b + 4u], grad_image[b + 5u], grad_image[b + 6u]);
        up.distance = grad_image[b + 7u];
        up.expected = grad_image[b + 9u];
        let normal = vec3<f32>(image[b + 4u], image[b + 5u], image[b + 6u]);
        let r = pixel_ray(px.x, px.y, params);
        let den = -dot(normal, r);
        let g_depth = grad_image[b + 8u];
        if den > DEPTH_MIN_DENOMINATOR && g_depth != 0.0 {
            up.distance += g_depth / den;
            up.normal += g_depth * image[b + 7u] / (den * den) * r;
        }
    }
    return up;
}

// The state before the walk's first (backmost) entry.
fn behind_start(px: vec2<u32>) -> Behind {
    var s = Behind();
    s.rgb = params.background.xyz;
    s.t = image[(px.y * params.width + px.x) * OUT_STRIDE + 11u];
    return s;
}

// Entry `r` for the pixel at `centre`, if its walk reached it (`walked`): false if it does
// not contribute there (alpha 0: state unchanged, `out` zero), else steps `s` past it and
// writes its gradient.
// Branch-free (a CPU driver turns every assignment under a divergent branch into a masked
// store): a non-contributing entry runs with alpha 0, which leaves the state as it is, and a
// zero alpha gradient, which zeroes every output.
fn entry_backward(
    r: Record,
    centre: vec2<f32>,
    up: Upstream,
    planar: bool,
    s: ptr<function, Behind>,
    out: ptr<function, EntryGrad>,
    walked: bool,
) -> bool {
    let d = centre - r.mean;
    let weight = gaussian_weight(r.conic, d);
    let og = r.opacity * weight;
    let cut = cut_alpha_select(og, params);
    let hit = walked && cut.x > 0.0;
    let alpha = select(0.0, cut.x, hit);
    let t = (*s).t / (1.0 - alpha);
    (*s).t = t;
    let w = alpha * t;
    var g_a = dot(up.rgb, r.rgb - (*s).rgb) + up.alpha * (1.0 - (*s).alpha);
    (*s).rgb = alpha * r.rgb + (1.0 - alpha) * (*s).rgb;
    (*s).alpha = alpha + (1.0 - alpha) * (*s).alpha;
    (*out).rgb = w * up.rgb;
    if planar {
        g_a += dot(up.normal, r.normal - (*s).normal) + up.distance * (r.distance - (*s).distance)
            + up.expected * (r.z - (*s).z);
        (*s).normal = alpha * r.normal + (1.0 - alpha) * (*s).normal;
        (*s).distance = alpha * r.distance + (1.0 - alpha) * (*s).distance;
        (*s).z = alpha * r.z + (1.0 - alpha) * (*s).z;
        (*out).normal = w * up.normal;
        (*out).distance = w * up.distance;
        (*out).z = w * up.expected;
    }
    g_a = select(0.0, g_a * t, hit);
    // alpha = cut(o * exp(power)), power = -(a dx^2 + c dy^2) / 2 - b dx dy, d = pixel - mean.
    let g_og = g_a * cut.y;
    let g_power = g_og * og;
    let conic = r.conic;
    (*out).opacity = g_og * weight;
    (*out).mean = g_power * vec2<f32>(conic.x * d.x + conic.y * d.y, conic.y * d.x + conic.z * d.y);
    (*out).mean_abs = abs((*out).mean);
    (*out).conic = vec3<f32>(-0.5 * d.x * d.x, -d.x * d.y, -0.5 * d.y * d.y) * g_power;
    return hit;
}

// Adds one entry's gradient into Gaussian g's record (zeros are skipped by grad_add).
fn add_entry(g: u32, e: EntryGrad) {
    let o = g * PROJ_STRIDE;
    grad_add(o, e.mean.x);
    grad_add(o + 1u, e.mean.y);
    grad_add(o + 2u, e.conic.x);
    grad_add(o + 3u, e.conic.y);
    grad_add(o + 4u, e.conic.z);
    grad_add(o + 5u, e.opacity);
    grad_add(o + 6u, e.rgb.x);
    grad_add(o + 7u, e.rgb.y);
    grad_add(o + 8u, e.rgb.z);
    grad_add(o + 9u, e.normal.x);
    grad_add(o + 10u, e.normal.y);
    grad_add(o + 11u, e.normal.z);
    grad_add(o + 12u, e.distance);
    grad_add(o + 13u, e.z);
    grad_add(o + 14u, e.mean_abs.x);
    grad_add(o + 15u, e.mean_abs.y);
}
